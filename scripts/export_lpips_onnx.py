#!/usr/bin/env python3
"""Export LPIPS (AlexNet, v0.1) to the ONNX layout `smokegs evaluate --Eval.lpips_model` reads.

Run once on a machine with internet access and PyTorch (this project's machines have
neither; the C++ side is tested on a tiny network with the same layout):

    python3 -m pip install torch torchvision lpips onnx
    python3 scripts/export_lpips_onnx.py --output lpips_alex_v0.1.onnx
    smokegs evaluate --pred_path renders/ --scene_path Scene/ --Eval.lpips_model lpips_alex_v0.1.onnx

Layout of the exported graph (see include/smokegs/eval/lpips.h):
  * input  "input": N x 3 x H x W, the image AFTER LPIPS' ScalingLayer, i.e.
    ((2 x - 1) - shift) / scale with x in [0,1]; smokegs applies it in C++;
  * outputs "feat0".."feat4": AlexNet relu1..relu5 (lpips.pretrained_networks.alexnet);
  * outputs "lin0".."lin4": the five learned 1x1 heads (Conv C->1, no bias) applied to
    the features. Only their weights matter: smokegs reads them from the graph and
    computes sum_l mean_hw sum_c w_c (f0/|f0| - f1/|f1|)^2 itself.
The script checks that this recombination reproduces lpips.LPIPS on random images.
"""

import argparse

import torch


class LpipsTrunk(torch.nn.Module):
    def __init__(self, model):
        super().__init__()
        net = model.net  # lpips.pretrained_networks.alexnet
        self.slices = torch.nn.ModuleList([net.slice1, net.slice2, net.slice3, net.slice4, net.slice5])
        # NetLinLayer = Sequential(Dropout, Conv2d(C, 1, 1, bias=False)); keep the conv.
        self.lins = torch.nn.ModuleList([lin.model[-1] for lin in model.lins])

    def forward(self, x):
        feats = []
        for s in self.slices:
            x = s(x)
            feats.append(x)
        heads = [lin(f) for lin, f in zip(self.lins, feats)]
        return tuple(feats) + tuple(heads)


def recombine(feats0, feats1, lins):
    total = 0.0
    for f0, f1, lin in zip(feats0, feats1, lins):
        n0 = f0 / (torch.sqrt(torch.sum(f0 ** 2, dim=1, keepdim=True)) + 1e-10)
        n1 = f1 / (torch.sqrt(torch.sum(f1 ** 2, dim=1, keepdim=True)) + 1e-10)
        w = lin.weight.view(1, -1, 1, 1)
        total = total + (w * (n0 - n1) ** 2).sum(dim=1).mean(dim=(1, 2))
    return total


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output", default="lpips_alex_v0.1.onnx")
    parser.add_argument("--opset", type=int, default=11)
    args = parser.parse_args()

    import lpips  # the official package (downloads the torchvision AlexNet weights once)

    model = lpips.LPIPS(net="alex", version="0.1").eval()
    trunk = LpipsTrunk(model).eval()

    # Check the recombination against the official forward pass first.
    torch.manual_seed(0)
    a = torch.rand(2, 3, 96, 128)
    b = torch.rand(2, 3, 96, 128)
    with torch.no_grad():
        official = model(a * 2 - 1, b * 2 - 1).flatten()
        outs_a = trunk(model.scaling_layer(a * 2 - 1))
        outs_b = trunk(model.scaling_layer(b * 2 - 1))
        ours = recombine(outs_a[:5], outs_b[:5], trunk.lins)
    err = (official - ours).abs().max().item()
    print(f"recombined vs official LPIPS: max |diff| = {err:.3g}")
    if err > 1e-5:
        raise SystemExit("recombination does not match lpips.LPIPS; not exporting")

    names = [f"feat{i}" for i in range(5)] + [f"lin{i}" for i in range(5)]
    dynamic = {"input": {0: "n", 2: "h", 3: "w"}}
    dynamic.update({n: {0: "n", 2: "h", 3: "w"} for n in names})
    torch.onnx.export(trunk, model.scaling_layer(a * 2 - 1), args.output, input_names=["input"],
                      output_names=names, dynamic_axes=dynamic, opset_version=args.opset,
                      do_constant_folding=True)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
