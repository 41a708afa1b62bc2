# libFuzzer targets for every reader of outside data (clang only):
#   cmake -S . -B build-fuzz -DSMOKEGS_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang
# scripts/fuzz.sh builds and runs them. The readers' sources are compiled into each
# target with ASan + UBSan + the fuzzer's coverage instrumentation.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SMOKEGS_FUZZ needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
endif()
set(fuzz_flags -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g -O1)
file(GLOB io_srcs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/io/*.cc)
# The PLY reader and the model it fills (no rasterizer needed).
set(ply_srcs ${PROJECT_SOURCE_DIR}/src/splat/ply.cc ${PROJECT_SOURCE_DIR}/src/splat/train_model.cc)
add_library(smokegs_io_fuzz STATIC ${io_srcs} ${ply_srcs})
target_compile_options(smokegs_io_fuzz PUBLIC -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -g -O1)
target_include_directories(smokegs_io_fuzz PUBLIC ${SMOKEGS_COMMON_INCLUDES})
target_link_libraries(smokegs_io_fuzz PUBLIC ${SMOKEGS_IO_DEPS})

# The checkpoint reader restores into a Trainer, and the medium reader's output is
# composited: the whole splat module (minus the files already above).
file(GLOB splat_srcs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/splat/*.cc)
list(REMOVE_ITEM splat_srcs ${ply_srcs})
add_library(smokegs_splat_fuzz STATIC ${splat_srcs})
target_compile_options(smokegs_splat_fuzz PUBLIC -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -g -O1)
target_link_libraries(smokegs_splat_fuzz PUBLIC smokegs_io_fuzz)

file(GLOB fuzz_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cc)
foreach(src ${fuzz_srcs})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${fuzz_flags})
  target_link_options(${name} PRIVATE ${fuzz_flags})
  target_link_libraries(${name} PRIVATE smokegs_io_fuzz)
  if(name STREQUAL "checkpoint_fuzz" OR name STREQUAL "medium_fuzz")
    target_link_libraries(${name} PRIVATE smokegs_splat_fuzz)
  endif()
endforeach()
