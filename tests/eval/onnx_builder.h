// A minimal ONNX (protobuf) writer for tests: builds tiny models by hand so the LPIPS
// path can be tested without Python's onnx package. Only the fields OpenCV's importer
// reads are written (ir_version, opset, graph nodes/initializers/inputs/outputs).
// Field numbers follow onnx/onnx.proto.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace smokegs::test {

class ProtoWriter {
 public:
  void Varint(uint64_t v) {
    while (v >= 0x80) {
      bytes_.push_back(char(uint8_t(v) | 0x80));
      v >>= 7;
    }
    bytes_.push_back(char(uint8_t(v)));
  }
  void Tag(int field, int wire_type) { Varint((uint64_t(field) << 3) | uint64_t(wire_type)); }
  void Int(int field, int64_t v) {
    Tag(field, 0);
    Varint(uint64_t(v));
  }
  void Bytes(int field, const std::string& s) {
    Tag(field, 2);
    Varint(s.size());
    bytes_ += s;
  }
  void Float(int field, float f) {
    Tag(field, 5);
    char b[4];
    std::memcpy(b, &f, 4);
    bytes_.append(b, 4);
  }
  void Message(int field, const ProtoWriter& m) { Bytes(field, m.bytes_); }
  const std::string& str() const { return bytes_; }

 private:
  std::string bytes_;
};

struct OnnxAttribute {
  std::string name;
  enum Kind { kInt, kInts, kFloat } kind = kInt;
  int64_t i = 0;
  std::vector<int64_t> ints;
  float f = 0;

  static OnnxAttribute Ints(const std::string& n, std::vector<int64_t> v) {
    OnnxAttribute a;
    a.name = n;
    a.kind = kInts;
    a.ints = std::move(v);
    return a;
  }
  static OnnxAttribute Int(const std::string& n, int64_t v) {
    OnnxAttribute a;
    a.name = n;
    a.kind = kInt;
    a.i = v;
    return a;
  }
};

class OnnxModelBuilder {
 public:
  void AddInitializer(const std::string& name, const std::vector<int64_t>& dims, const std::vector<float>& values) {
    ProtoWriter t;
    for (int64_t d : dims) t.Int(1, d);
    t.Int(2, 1);  // FLOAT
    t.Bytes(8, name);
    std::string raw(values.size() * 4, '\0');
    std::memcpy(raw.data(), values.data(), raw.size());
    t.Bytes(9, raw);
    graph_.Message(5, t);
  }

  void AddNode(const std::string& op_type, const std::vector<std::string>& inputs,
               const std::vector<std::string>& outputs, const std::vector<OnnxAttribute>& attributes = {}) {
    ProtoWriter n;
    for (const auto& s : inputs) n.Bytes(1, s);
    for (const auto& s : outputs) n.Bytes(2, s);
    n.Bytes(3, outputs.front() + "_node");
    n.Bytes(4, op_type);
    for (const OnnxAttribute& a : attributes) {
      ProtoWriter w;
      w.Bytes(1, a.name);
      if (a.kind == OnnxAttribute::kInt) {
        w.Int(3, a.i);
        w.Int(20, 2);
      } else if (a.kind == OnnxAttribute::kInts) {
        for (int64_t v : a.ints) w.Int(8, v);
        w.Int(20, 7);
      } else {
        w.Float(2, a.f);
        w.Int(20, 1);
      }
      n.Message(5, w);
    }
    nodes_.push_back(n);
  }

  void AddInput(const std::string& name, const std::vector<int64_t>& dims) {
    graph_inputs_.push_back(ValueInfo(name, dims));
  }
  void AddOutput(const std::string& name, const std::vector<int64_t>& dims) {
    graph_outputs_.push_back(ValueInfo(name, dims));
  }

  std::string Serialize() const {
    ProtoWriter graph;
    for (const auto& n : nodes_) graph.Message(1, n);
    graph.Bytes(2, "tiny_graph");
    // Initializers were written straight into graph_.
    std::string body = graph.str() + graph_.str();
    ProtoWriter io;
    for (const auto& v : graph_inputs_) io.Message(11, v);
    for (const auto& v : graph_outputs_) io.Message(12, v);
    body += io.str();

    ProtoWriter model;
    model.Int(1, 7);  // ir_version
    model.Bytes(2, "smokegs_test");
    ProtoWriter opset;
    opset.Bytes(1, "");
    opset.Int(2, 11);
    model.Message(8, opset);
    model.Tag(7, 2);
    model.Varint(body.size());
    return model.str() + body;
  }

 private:
  static ProtoWriter ValueInfo(const std::string& name, const std::vector<int64_t>& dims) {
    ProtoWriter shape;
    for (int64_t d : dims) {
      ProtoWriter dim;
      if (d > 0)
        dim.Int(1, d);
      else
        dim.Bytes(2, "N");
      shape.Message(1, dim);
    }
    ProtoWriter tensor;
    tensor.Int(1, 1);  // FLOAT
    tensor.Message(2, shape);
    ProtoWriter type;
    type.Message(1, tensor);
    ProtoWriter v;
    v.Bytes(1, name);
    v.Message(2, type);
    return v;
  }

  ProtoWriter graph_;  // initializers
  std::vector<ProtoWriter> nodes_;
  std::vector<ProtoWriter> graph_inputs_;
  std::vector<ProtoWriter> graph_outputs_;
};

}  // namespace smokegs::test
