# USER-RUBBLE: builds the LAMMPS plugin rubbleplugin.so from src/USER-RUBBLE.
#
# Two ways to find LAMMPS:
#  1. An installed LAMMPS (cluster route): -D LAMMPS_DIR=<prefix>/lib/cmake/LAMMPS or a
#     CMAKE_PREFIX_PATH containing it; found with find_package(LAMMPS CONFIG). That LAMMPS must
#     have been built with -D PKG_PLUGIN=on -D BUILD_SHARED_LIBS=on and its headers installed.
#  2. Otherwise the `lammps` wheel of the Python interpreter given by Python3_EXECUTABLE (or the
#     active virtual environment). The wheel's own LAMMPSConfig.cmake resolves its prefix one
#     level too high, so it is not used; headers, liblammps.so.0 and -DLAMMPS_SMALLBIG are taken
#     directly, and MPI comes from the `mpich` wheel in the same environment.
cmake_minimum_required(VERSION 3.16)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_BINARY_DIR)
  message(FATAL_ERROR "USER-RUBBLE: in-source builds are not allowed. Use e.g. "
                      "`cmake -S . -B build` (and remove CMakeCache.txt and CMakeFiles/ here).")
endif()
project(USER-RUBBLE VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Oldest LAMMPS accepted: 2 Aug 2023 (stable). The plugin is built and tested against the stable
# releases of 2 Aug 2023, 29 Aug 2024 and 22 Jul 2025 (README, "LAMMPS releases"; the Makefile's
# LAMMPS_OLDEST is the same release). Older releases are untested, so they are refused before
# anything is compiled instead of failing somewhere in a build or a run.
set(RUBBLE_MIN_LAMMPS_NUM 20230802)
set(RUBBLE_MIN_LAMMPS_TEXT "2 Aug 2023")

# RUBBLE_BUILT_NUM (YYYYMMDD, LAMMPS' numbering) from a version such as 2025.7.22 or
# 2025.7.22.4.0, and the refusal of a release older than the oldest supported one. Called as
# soon as each way of finding LAMMPS knows the version, before MPI and the rest are looked for.
macro(rubble_check_lammps_version _version _how)
  string(REPLACE "." ";" _v "${_version}")
  list(GET _v 0 _y)
  list(GET _v 1 _m)
  list(GET _v 2 _d)
  math(EXPR RUBBLE_BUILT_NUM "${_y} * 10000 + ${_m} * 100 + ${_d}")
  message(STATUS "USER-RUBBLE: using ${_how}, LAMMPS version ${_version} (${RUBBLE_BUILT_NUM})")
  if(RUBBLE_BUILT_NUM LESS RUBBLE_MIN_LAMMPS_NUM)
    message(FATAL_ERROR "USER-RUBBLE: LAMMPS ${_version} (${RUBBLE_BUILT_NUM}) is older than the "
                        "oldest supported release, ${RUBBLE_MIN_LAMMPS_TEXT} "
                        "(${RUBBLE_MIN_LAMMPS_NUM}). Build against ${RUBBLE_MIN_LAMMPS_TEXT} or "
                        "a newer stable release (README, \"LAMMPS releases\").")
  endif()
endmacro()

# Test hook: pretend the plugin was built for another LAMMPS version (to exercise the load check).
set(RUBBLE_FAKE_BUILD_VERSION "" CACHE STRING "testing only: numeric LAMMPS version to record")

if(LAMMPS_DIR OR CMAKE_PREFIX_PATH)
  find_package(LAMMPS CONFIG QUIET)
  if(NOT LAMMPS_FOUND)
    message(FATAL_ERROR
      "USER-RUBBLE: no LAMMPS CMake package found at LAMMPS_DIR='${LAMMPS_DIR}' "
      "CMAKE_PREFIX_PATH='${CMAKE_PREFIX_PATH}'. Point LAMMPS_DIR at the directory holding "
      "LAMMPSConfig.cmake of a LAMMPS installed with -D PKG_PLUGIN=on -D BUILD_SHARED_LIBS=on "
      "(usually <prefix>/lib/cmake/LAMMPS), or drop it to build against the Python wheel.")
  endif()
  # LAMMPS_VERSION from the config file looks like 2025.7.22 (or with a fourth update number).
  rubble_check_lammps_version("${LAMMPS_VERSION}" "installed LAMMPS (${LAMMPS_DIR})")
  find_package(MPI REQUIRED COMPONENTS CXX)
  set(RUBBLE_LAMMPS_TARGETS LAMMPS::lammps MPI::MPI_CXX)
else()
  find_package(Python3 COMPONENTS Interpreter)
  if(NOT Python3_Interpreter_FOUND)
    message(FATAL_ERROR "USER-RUBBLE: no LAMMPS found: neither LAMMPS_DIR nor a Python "
                        "interpreter with the `lammps` wheel. Run `make` (creates .venv) or pass "
                        "-D LAMMPS_DIR=<prefix>/lib/cmake/LAMMPS.")
  endif()
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c
      "import importlib.util as u, os, sys; s=u.find_spec('lammps'); s or sys.exit(1); print(os.path.dirname(s.origin))"
    OUTPUT_VARIABLE _lmp_pkg OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0 OR NOT EXISTS "${_lmp_pkg}/include/lammps/lammps.h")
    message(FATAL_ERROR "USER-RUBBLE: the Python at ${Python3_EXECUTABLE} has no `lammps` wheel "
                        "with headers (looked for <site-packages>/lammps/include/lammps/lammps.h). "
                        "Run `make venv` or `pip install -r requirements.txt`, or give "
                        "-D LAMMPS_DIR=<prefix>/lib/cmake/LAMMPS.")
  endif()
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c "import importlib.metadata as m; print(m.version('lammps'))"
    OUTPUT_VARIABLE LAMMPS_VERSION OUTPUT_STRIP_TRAILING_WHITESPACE)
  rubble_check_lammps_version("${LAMMPS_VERSION}" "Python wheel (${_lmp_pkg})")
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c
      "import importlib.metadata as m, pathlib; f=[p for p in m.files('mpich') if p.name in ('mpi.h','libmpi.so.12')]; print(';'.join(str(p.locate().resolve()) for p in f))"
    OUTPUT_VARIABLE _mpi_files OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc2)
  set(_mpi_inc "")
  set(_mpi_lib "")
  foreach(_f IN LISTS _mpi_files)
    if(_f MATCHES "mpi\\.h$")
      get_filename_component(_mpi_inc "${_f}" DIRECTORY)
    elseif(_f MATCHES "libmpi\\.so\\.12$")
      set(_mpi_lib "${_f}")
    endif()
  endforeach()
  if(NOT _mpi_inc OR NOT _mpi_lib)
    message(FATAL_ERROR "USER-RUBBLE: the `lammps` wheel needs the `mpich` wheel (mpi.h and "
                        "libmpi.so.12) in the same environment; none found. "
                        "`pip install -r requirements.txt` installs it.")
  endif()
  # The 2023 and 2024 wheels carry their own MPICH in lammps.libs (renamed by auditwheel, found
  # by liblammps' RPATH) instead of needing the mpich wheel's. The plugin must call the very MPI
  # that LAMMPS initialised, so it links that copy; the mpich wheel's mpi.h still serves to
  # compile, since MPICH's ABI (integer handles, the constants' values) is the same from MPICH 3
  # on. The mpich wheel then only provides mpirun.
  file(GLOB _bundled_mpi "${_lmp_pkg}/../lammps.libs/libmpi-*.so*"
                         "${_lmp_pkg}/../lammps.libs/libmpich-*.so*")
  list(FILTER _bundled_mpi EXCLUDE REGEX "libmpichcxx")
  if(_bundled_mpi)
    list(GET _bundled_mpi 0 _mpi_lib)
    get_filename_component(_mpi_lib "${_mpi_lib}" REALPATH)
    message(STATUS "USER-RUBBLE: the wheel carries its own MPI, linking ${_mpi_lib}")
  endif()
  add_library(rubble_lammps SHARED IMPORTED)
  set_target_properties(rubble_lammps PROPERTIES
    IMPORTED_LOCATION "${_lmp_pkg}/liblammps.so.0"
    INTERFACE_INCLUDE_DIRECTORIES "${_lmp_pkg}/include/lammps;${_mpi_inc}"
    INTERFACE_COMPILE_DEFINITIONS "LAMMPS_SMALLBIG")
  add_library(rubble_mpi SHARED IMPORTED)
  set_target_properties(rubble_mpi PROPERTIES IMPORTED_LOCATION "${_mpi_lib}")
  set(RUBBLE_LAMMPS_TARGETS rubble_lammps rubble_mpi)
  # The plugin passes std::string across into liblammps (Error::all, utils::...), so both must
  # use the same libstdc++ string ABI. The 2023 and 2024 wheels were compiled with the pre-C++11
  # one (manylinux2014's compiler), the 2025 wheel with the C++11 one. Ask the library: its
  # Error::all(const std::string &, int, const std::string &) is mangled with "Ss" (the old
  # std::string) under the former, with "NSt7__cxx11..." under the latter.
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c
      "import sys; print(int(b'_ZN9LAMMPS_NS5Error3allERKSsi' in open(sys.argv[1],'rb').read()))"
      "${_lmp_pkg}/liblammps.so.0"
    OUTPUT_VARIABLE _old_string_abi OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(_old_string_abi)
    message(STATUS "USER-RUBBLE: the wheel's liblammps uses the pre-C++11 std::string ABI; "
                   "compiling with _GLIBCXX_USE_CXX11_ABI=0")
    add_compile_definitions(_GLIBCXX_USE_CXX11_ABI=0)
  endif()
endif()

if(RUBBLE_FAKE_BUILD_VERSION)
  set(RUBBLE_BUILT_NUM "${RUBBLE_FAKE_BUILD_VERSION}")
  message(WARNING "USER-RUBBLE: recording fake LAMMPS version ${RUBBLE_BUILT_NUM} (testing)")
endif()

file(GLOB RUBBLE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE/*.cpp)
set(RUBBLE_SKIP "" CACHE STRING "development only: source basenames to leave out")
foreach(_skip IN LISTS RUBBLE_SKIP)
  list(FILTER RUBBLE_SOURCES EXCLUDE REGEX "/${_skip}\\.cpp$")
endforeach()
# the gravity library is its own target (below), linked into the plugin
list(FILTER RUBBLE_SOURCES EXCLUDE REGEX "/rubble_gravity_[a-z]+\\.cpp$")
# the AVX-512 loop (below) last, after every file compiled for the plugin's own -march
list(FILTER RUBBLE_SOURCES EXCLUDE REGEX "/pair_rubble_batch_avx512\\.cpp$")
list(APPEND RUBBLE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE/pair_rubble_batch_avx512.cpp)
add_library(rubbleplugin MODULE ${RUBBLE_SOURCES})
target_link_libraries(rubbleplugin PRIVATE ${RUBBLE_LAMMPS_TARGETS})
target_compile_definitions(rubbleplugin PRIVATE RUBBLE_BUILT_LAMMPS_NUM=${RUBBLE_BUILT_NUM}
                                                RUBBLE_PACKAGE_VERSION="${PROJECT_VERSION}")
target_compile_options(rubbleplugin PRIVATE -Wall -Wextra)
# The batched contact kernel of pair rubble (pair_rubble_batch.cpp, with the lane-wise laws of
# rubble_contact_batch.h) is a `#pragma omp simd` loop, one SIMD lane per contact:
# honour the pragma without linking OpenMP, let square roots vectorise (errno is never read),
# and let both sides of a lane-wise choice be computed (the plugin never traps floating-point
# exceptions). Results do not change; only that file is compiled so.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang|IntelLLVM")
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE/pair_rubble_batch.cpp
    PROPERTIES COMPILE_OPTIONS "-fopenmp-simd;-fno-math-errno;-fno-trapping-math")
endif()

# Instruction set. The plugin is compiled on the machine that runs it, so by default it uses AVX2
# and FMA when this CPU and compiler have them (-march=x86-64-v3): the contact kernel then needs
# about a third fewer instructions. RUBBLE_ARCH=none builds for any x86-64 (e.g. when login and
# compute nodes differ), native for this exact CPU, or any other -march value.
set(RUBBLE_ARCH "auto" CACHE STRING "auto, none, native, or a -march value")
if(RUBBLE_ARCH STREQUAL "auto")
  include(CheckCXXSourceRuns)
  set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v3")
  check_cxx_source_runs("int main(){__builtin_cpu_init(); return !(__builtin_cpu_supports(\"avx2\") && __builtin_cpu_supports(\"fma\"));}" RUBBLE_HAVE_X86_64_V3)
  unset(CMAKE_REQUIRED_FLAGS)
  if(RUBBLE_HAVE_X86_64_V3)
    set(_rubble_march "x86-64-v3")
  endif()
elseif(NOT RUBBLE_ARCH STREQUAL "none")
  set(_rubble_march "${RUBBLE_ARCH}")
endif()
if(_rubble_march)
  target_compile_options(rubbleplugin PRIVATE -march=${_rubble_march})
  message(STATUS "USER-RUBBLE: compiling for -march=${_rubble_march} (RUBBLE_ARCH=${RUBBLE_ARCH})")
else()
  message(STATUS "USER-RUBBLE: compiling for generic x86-64 (RUBBLE_ARCH=${RUBBLE_ARCH})")
endif()
# The batched contact loop a second time for x86-64-v4 (pair_rubble_batch_avx512.cpp), which
# pair rubble runs where the CPU has AVX-512 (checked at run time, so the plugin still runs on any
# x86-64-v3 CPU, and under valgrind, which hides AVX-512). Its forces are those of the x86-64-v3
# loop, to the bit on one rank (docs/pair_rubble.md); on the bench packing (bench/pair_rubble.py) it takes ~0.75 of the
# pair time on an AVX-512 EPYC. Only with RUBBLE_ARCH=auto on an x86-64-v3 build. The file is
# linked after pair_rubble_batch.cpp, which emits the same inline functions first (the linker
# keeps the first copy, compiled for x86-64-v3).
option(RUBBLE_AVX512 "also compile the batched contact loop for x86-64-v4, chosen at run time" ON)
set(_rubble_avx512 "${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE/pair_rubble_batch_avx512.cpp")
if(RUBBLE_AVX512 AND RUBBLE_ARCH STREQUAL "auto" AND _rubble_march STREQUAL "x86-64-v3")
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag("-march=x86-64-v4" RUBBLE_HAVE_MARCH_X86_64_V4)
  if(RUBBLE_HAVE_MARCH_X86_64_V4)
    set_source_files_properties(${_rubble_avx512} PROPERTIES COMPILE_OPTIONS
      "-fopenmp-simd;-fno-math-errno;-fno-trapping-math;-march=x86-64-v4")
    target_compile_definitions(rubbleplugin PRIVATE RUBBLE_AVX512_BATCH)
    message(STATUS "USER-RUBBLE: the batched contact loop also for -march=x86-64-v4 (run-time choice)")
  endif()
endif()

# ---- gravity library (begin) ----------------------------------------------------------------
# The octree, walks, kernels and expansions of fix gravity/tree, without LAMMPS or MPI
# (src/USER-RUBBLE/rubble_gravity_*): compiled once with the plugin's flags and linked into the
# plugin and into the C++ unit tests.
set(RUBBLE_GRAVITY_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE/rubble_gravity_tree.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE/rubble_gravity_fmm.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE/rubble_gravity_refresh.cpp)
add_library(rubble_gravity OBJECT ${RUBBLE_GRAVITY_SOURCES})
target_include_directories(rubble_gravity PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE)
target_compile_options(rubble_gravity PRIVATE -Wall -Wextra)
if(_rubble_march)
  target_compile_options(rubble_gravity PRIVATE -march=${_rubble_march})
endif()
set_target_properties(rubble_gravity PROPERTIES CXX_VISIBILITY_PRESET hidden
                      VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(rubbleplugin PRIVATE rubble_gravity)
# ---- gravity library (end) ------------------------------------------------------------------

# ---- C++ unit tests (tests/cpp; no LAMMPS needed): `cd build && ctest --output-on-failure`
option(RUBBLE_TESTS "build the C++ unit tests of the gravity library and the contact laws (ctest)"
       ON)
if(RUBBLE_TESTS)
  enable_testing()
endif()

# ---- C++ unit tests of the gravity library (begin) ------------------------------------------
# tests/cpp/test_gravity_tree.cpp (the tree, walks and expansions) and
# tests/cpp/test_gravity_refresh.cpp (the reuse between refreshes) against exact direct sums,
# known rigid motions and analytic fields; ctest runs each case as gravity_tree.NAME or
# gravity_refresh.NAME.
if(RUBBLE_TESTS)
  enable_testing()
  set(RUBBLE_GRAVITY_TREE_CASES exact_theta0 error_falls_with_theta error_falls_with_order
      rms_default_theta uniform_ball_interior fmm_against_direct translation_invariance
      subset_of_targets net_force)
  set(RUBBLE_GRAVITY_REFRESH_CASES best_rotation rigid_motion movers_exact stretch_within_tol
      momentum_balance decisions frozen_energy points_walk restore)
  foreach(_t tree refresh)
    add_executable(test_gravity_${_t} ${CMAKE_CURRENT_SOURCE_DIR}/tests/cpp/test_gravity_${_t}.cpp)
    target_link_libraries(test_gravity_${_t} PRIVATE rubble_gravity)
    target_compile_options(test_gravity_${_t} PRIVATE -Wall -Wextra)
    string(TOUPPER ${_t} _T)
    foreach(_case IN LISTS RUBBLE_GRAVITY_${_T}_CASES)
      add_test(NAME gravity_${_t}.${_case} COMMAND test_gravity_${_t} ${_case})
    endforeach()
  endforeach()
endif()
# ---- C++ unit tests of the gravity library (end) --------------------------------------------

# Only lammpsplugin_init is called from outside; hiding the rest lets the compiler inline the
# contact kernels instead of calling them through the PLT.
set_target_properties(rubbleplugin PROPERTIES CXX_VISIBILITY_PRESET hidden
                      VISIBILITY_INLINES_HIDDEN ON)
set_target_properties(rubbleplugin PROPERTIES PREFIX "" SUFFIX ".so"
                      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

# C++ unit tests of the contact laws (tests/cpp, run by ctest). The law headers need nothing
# from LAMMPS, so neither do the tests. The batch test is compiled like the batched kernel.
if(RUBBLE_TESTS)
  foreach(_t test_contact_laws test_contact_batch)
    add_executable(${_t} ${CMAKE_CURRENT_SOURCE_DIR}/tests/cpp/${_t}.cpp)
    target_include_directories(${_t} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src/USER-RUBBLE)
    target_compile_options(${_t} PRIVATE -Wall -Wextra)
    if(_rubble_march)
      target_compile_options(${_t} PRIVATE -march=${_rubble_march})
    endif()
    add_test(NAME ${_t} COMMAND ${_t})
  endforeach()
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang|IntelLLVM")
    target_compile_options(test_contact_batch PRIVATE -fopenmp-simd -fno-math-errno
                                                      -fno-trapping-math)
  endif()
endif()
