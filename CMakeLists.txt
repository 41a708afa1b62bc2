cmake_minimum_required(VERSION 3.25)
project(SmokeGS VERSION 0.1.0 LANGUAGES CXX C)

# ---------------------------------------------------------------------------
# Build options
# ---------------------------------------------------------------------------
option(SMOKEGS_NATIVE "Compile for the host CPU (-march=native)" ON)
option(SMOKEGS_SANITIZE "Build everything with AddressSanitizer + UBSan" OFF)
option(SMOKEGS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SMOKEGS_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# GCC 12 warns about every member a C++20 designated initializer leaves out (the point
# of designated initializers: `Stage{.name = ..., .summary = ...}`); GCC 14 no longer does.
add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers)
if(SMOKEGS_NATIVE)
  add_compile_options(-march=native)
endif()
set(SMOKEGS_SANITIZER_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
if(SMOKEGS_SANITIZE)
  add_compile_options(${SMOKEGS_SANITIZER_FLAGS})
  add_link_options(${SMOKEGS_SANITIZER_FLAGS})
endif()

# ---------------------------------------------------------------------------
# Dependencies: Debian packages only (scripts/install_deps.sh installs them)
# ---------------------------------------------------------------------------
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# videoio: smokegs reads smoky videos and writes restored.mp4 (Debian's OpenCV 4.6 has the FFmpeg
# backend; it writes MPEG-4 Part 2 ("mp4v"), its H.264 needs an encoder Debian's FFmpeg may lack).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d ximgproc dnn videoio)
find_package(nlohmann_json 3 REQUIRED)
find_package(JPEG REQUIRED)
find_package(TBB REQUIRED)
find_package(Ceres REQUIRED)
find_package(flann REQUIRED)
find_package(embree 3 REQUIRED)

# ---------------------------------------------------------------------------
# Modules: one library per pipeline stage, sources globbed from src/<module>/
# so that adding a file never needs a CMake edit. Order respects dependencies.
# ---------------------------------------------------------------------------
set(SMOKEGS_COMMON_INCLUDES
  ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${CMAKE_CURRENT_SOURCE_DIR})

# smokegs_add_module(<name> [DEPS ...]) -> target smokegs_<name>
function(smokegs_add_module name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS
    ${CMAKE_CURRENT_SOURCE_DIR}/src/${name}/*.cc)
  if(NOT srcs)
    return()
  endif()
  add_library(smokegs_${name} STATIC ${srcs})
  target_include_directories(smokegs_${name} PUBLIC ${SMOKEGS_COMMON_INCLUDES})
  target_link_libraries(smokegs_${name} PUBLIC ${ARG_DEPS})
  set(SMOKEGS_MODULES ${SMOKEGS_MODULES} smokegs_${name} PARENT_SCOPE)
endfunction()

# Thin adapters to third-party APIs: third_party_glue/<name>/*.cc -> smokegs_glue_<name>
function(smokegs_add_glue name)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS
    ${CMAKE_CURRENT_SOURCE_DIR}/third_party_glue/${name}/*.cc)
  if(NOT srcs)
    return()
  endif()
  add_library(smokegs_glue_${name} STATIC ${srcs})
  target_include_directories(smokegs_glue_${name} PUBLIC ${SMOKEGS_COMMON_INCLUDES})
  target_link_libraries(smokegs_glue_${name} PUBLIC ${ARG_DEPS})
  set(SMOKEGS_MODULES ${SMOKEGS_MODULES} smokegs_glue_${name} PARENT_SCOPE)
endfunction()

set(SMOKEGS_MODULES)
set(SMOKEGS_IO_DEPS Eigen3::Eigen ${OpenCV_LIBS} nlohmann_json::nlohmann_json JPEG::JPEG
  TBB::tbb Threads::Threads)

# A fuzzing build (clang) builds only the libFuzzer targets of the readers.
option(SMOKEGS_FUZZ "Build only the libFuzzer targets (needs clang)" OFF)
if(SMOKEGS_FUZZ)
  add_subdirectory(tests/fuzz)
  return()
endif()
smokegs_add_module(io DEPS ${SMOKEGS_IO_DEPS})
# COLMAP's number formatting must be bit-exact: no FMA contraction in the model I/O.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/io/colmap_model.cc
  PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")

smokegs_add_glue(colmap DEPS smokegs_io)
smokegs_add_glue(embree DEPS smokegs_io embree)
smokegs_add_glue(flann DEPS smokegs_io flann::flann_cpp)
smokegs_add_glue(ceres DEPS smokegs_io Ceres::ceres)

smokegs_add_module(dehaze DEPS smokegs_io)
smokegs_add_module(splat DEPS smokegs_io smokegs_glue_flann)  # FLANN: initial Gaussian scales
# Adam's sqrt vectorises only without errno (the result is the same IEEE sqrt).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/splat/adam.cc PROPERTIES COMPILE_OPTIONS "-fno-math-errno")
# The projection backward's lane vectors never cross a call outside project_lanes.cc, so
# GCC's note that their ABI depends on -march does not apply (builds without -march=native).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/splat/project_lanes.cc PROPERTIES COMPILE_OPTIONS "-Wno-psabi")
# synth reports its scenes' smoky-vs-clean PSNR with eval's metric.
smokegs_add_module(synth DEPS smokegs_io smokegs_eval $<TARGET_NAME_IF_EXISTS:smokegs_glue_embree>)
smokegs_add_module(priors DEPS smokegs_io $<TARGET_NAME_IF_EXISTS:smokegs_splat>
  $<TARGET_NAME_IF_EXISTS:smokegs_glue_embree>)
smokegs_add_module(eval DEPS smokegs_io)
smokegs_add_module(harmonize DEPS smokegs_io)
smokegs_add_module(refine DEPS smokegs_io $<TARGET_NAME_IF_EXISTS:smokegs_splat>
  $<TARGET_NAME_IF_EXISTS:smokegs_glue_ceres>)
smokegs_add_module(pipeline DEPS ${SMOKEGS_MODULES})

# ---------------------------------------------------------------------------
# The smokegs CLI: every src/exe/commands/*.cc registers one subcommand.
# ---------------------------------------------------------------------------
file(GLOB_RECURSE SMOKEGS_EXE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/exe/*.cc)
add_executable(smokegs ${SMOKEGS_EXE_SOURCES})
target_include_directories(smokegs PRIVATE ${SMOKEGS_COMMON_INCLUDES})
target_link_libraries(smokegs PRIVATE ${SMOKEGS_MODULES})

if(SMOKEGS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
