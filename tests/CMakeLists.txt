find_package(GTest REQUIRED)
include(GoogleTest)

set(SMOKEGS_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH
  "Read-only shared data (tests that need it skip when absent)")

# One test executable per module: tests/<module>/*_test.cc -> smokegs_<module>_tests.
function(smokegs_add_module_tests module)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*_test.cc)
  if(NOT srcs OR NOT TARGET smokegs_${module})
    return()
  endif()
  set(target smokegs_${module}_tests)
  add_executable(${target} ${srcs} ${CMAKE_CURRENT_SOURCE_DIR}/test_util.cc)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  # A module's tests link only that module (and what it depends on), so stages can be
  # developed side by side; tests that run the CLI need `smokegs` built (the default
  # `all` target and scripts/test.sh build it).
  target_link_libraries(${target} PRIVATE smokegs_${module} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${target} PRIVATE
    SMOKEGS_SHARED_DIR="${SMOKEGS_SHARED_DIR}"
    SMOKEGS_BINARY="$<TARGET_FILE:smokegs>"
    SMOKEGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

foreach(module io dehaze splat synth priors eval harmonize refine pipeline)
  smokegs_add_module_tests(${module})
endforeach()
file(GLOB glue_test_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/glue/*_test.cc)
if(glue_test_srcs)
  add_executable(smokegs_glue_tests ${glue_test_srcs} ${CMAKE_CURRENT_SOURCE_DIR}/test_util.cc)
  target_include_directories(smokegs_glue_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(smokegs_glue_tests PRIVATE ${SMOKEGS_MODULES} GTest::gtest GTest::gtest_main)
  target_compile_definitions(smokegs_glue_tests PRIVATE
    SMOKEGS_SHARED_DIR="${SMOKEGS_SHARED_DIR}" SMOKEGS_BINARY="$<TARGET_FILE:smokegs>"
    SMOKEGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(smokegs_glue_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endif()

# The readers of outside data also run under ASan + UBSan in every build: the io
# sources and their tests are compiled a second time with the sanitizers.
if(NOT SMOKEGS_SANITIZE)
  file(GLOB_RECURSE io_srcs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/io/*.cc)
  file(GLOB io_test_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/io/*_test.cc)
  add_executable(smokegs_io_tests_asan ${io_srcs} ${io_test_srcs}
    ${CMAKE_CURRENT_SOURCE_DIR}/test_util.cc)
  target_include_directories(smokegs_io_tests_asan PRIVATE ${SMOKEGS_COMMON_INCLUDES}
    ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(smokegs_io_tests_asan PRIVATE ${SMOKEGS_SANITIZER_FLAGS} -O1)
  target_link_options(smokegs_io_tests_asan PRIVATE ${SMOKEGS_SANITIZER_FLAGS})
  target_link_libraries(smokegs_io_tests_asan PRIVATE ${SMOKEGS_IO_DEPS}
    GTest::gtest GTest::gtest_main)
  target_compile_definitions(smokegs_io_tests_asan PRIVATE
    SMOKEGS_SHARED_DIR="${SMOKEGS_SHARED_DIR}" SMOKEGS_BINARY="$<TARGET_FILE:smokegs>"
    SMOKEGS_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SMOKEGS_UNDER_ASAN=1)
  set_source_files_properties(${PROJECT_SOURCE_DIR}/src/io/colmap_model.cc
    TARGET_DIRECTORY smokegs_io_tests_asan PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
  gtest_discover_tests(smokegs_io_tests_asan TEST_SUFFIX .asan DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT 600 ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0")
endif()

if(SMOKEGS_BUILD_BENCHMARKS)
  find_package(benchmark QUIET)
  if(benchmark_FOUND)
    file(GLOB bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/*_bench.cc)
    # tests/bench/<module>_bench.cc -> smokegs_<module>_bench, linking smokegs_<module>.
    foreach(src ${bench_srcs})
      get_filename_component(name ${src} NAME_WE)
      string(REGEX REPLACE "_bench$" "" bench_module ${name})
      if(NOT TARGET smokegs_${bench_module})
        continue()
      endif()
      add_executable(smokegs_${name} ${src})
      target_include_directories(smokegs_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
      target_link_libraries(smokegs_${name} PRIVATE smokegs_${bench_module} benchmark::benchmark)
      target_compile_definitions(smokegs_${name} PRIVATE SMOKEGS_SHARED_DIR="${SMOKEGS_SHARED_DIR}")
    endforeach()
  endif()
endif()

# Crash safety of long runs: 20 random SIGKILLs of `smokegs train`, each resumed, must end
# bit-identical to an uninterrupted run.
add_test(NAME train_kill_resume_loop
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/kill_resume_test.sh $<TARGET_FILE:smokegs> 20
          ${CMAKE_BINARY_DIR}/kill_resume_work)
set_tests_properties(train_kill_resume_loop PROPERTIES TIMEOUT 600)
# The same for the whole pipeline: SIGKILLs inside the source, a donor and a baseline.
add_test(NAME pipeline_kill_resume
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/pipeline_kill_resume_test.sh $<TARGET_FILE:smokegs> 3
          ${CMAKE_BINARY_DIR}/pipeline_kill_resume_work)
set_tests_properties(pipeline_kill_resume PROPERTIES TIMEOUT 900)
# `smokegs batch --emit_slurm` submitted for real to a one-node Slurm started by the test
# (skipped, exit 77, where slurmctld / slurmd / munge are not installed).
add_test(NAME slurm_end_to_end
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/slurm_end_to_end_test.sh $<TARGET_FILE:smokegs>
          ${CMAKE_BINARY_DIR}/slurm_end_to_end_work)
set_tests_properties(slurm_end_to_end PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77)
