# camgeo._core: the compiled C++17 kernels, bound with nanobind, on Eigen's headers.
#
# Built by scikit-build-core (pip install .); every dependency comes from PyPI:
# nanobind, and Eigen from cmeel-eigen (its config lies under
# <site-packages>/cmeel.prefix/share/eigen3/cmake). For a quick rebuild in a source
# checkout without pip, see tools/build_core.sh: the module is then written into
# src/camgeo/ next to the Python sources.
cmake_minimum_required(VERSION 3.18...3.31)
project(camgeo_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# -O3, portable: no -march=native unless the builder asks for it (CAMGEO_NATIVE=ON).
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
option(CAMGEO_NATIVE "Optimize for the building machine's CPU (-march=native)" OFF)

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)

# nanobind: from the build environment's site-packages.
if(NOT nanobind_DIR)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
    OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_DIR)
endif()
find_package(nanobind CONFIG REQUIRED)

# Eigen: cmeel-eigen installs under <prefix>/cmeel.prefix; search each prefix's
# cmeel.prefix, and the running interpreter's site-packages.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c "import site, sysconfig; print(';'.join([sysconfig.get_paths()['purelib'], sysconfig.get_paths()['platlib']] + site.getsitepackages()))"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CAMGEO_SITE_PACKAGES)
set(CAMGEO_CMEEL_PREFIXES "")
foreach(prefix IN LISTS CMAKE_PREFIX_PATH CAMGEO_SITE_PACKAGES)
  if(EXISTS "${prefix}/cmeel.prefix")
    list(APPEND CAMGEO_CMEEL_PREFIXES "${prefix}/cmeel.prefix")
  endif()
endforeach()
list(APPEND CMAKE_PREFIX_PATH ${CAMGEO_CMEEL_PREFIXES})
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# One binding file per room (cpp/<room>/bindings.cpp), kernels beside it.
file(GLOB_RECURSE CAMGEO_CORE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/cpp/*.cpp")
nanobind_add_module(_core NB_STATIC NOMINSIZE ${CAMGEO_CORE_SOURCES})
target_include_directories(_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/cpp")
target_link_libraries(_core PRIVATE Eigen3::Eigen)
find_package(Threads REQUIRED)
target_link_libraries(_core PRIVATE Threads::Threads)
# Eigen asserts nothing in kernels the Python side has checked; IEEE arithmetic is kept
# (no -ffast-math): kernels are held to their NumPy references to the last bits.
target_compile_definitions(_core PRIVATE EIGEN_NO_DEBUG EIGEN_DONT_PARALLELIZE)
# No contraction of a*b + c into FMA (GCC contracts by default wherever the target has FMA,
# as the run-time AVX2/AVX-512 copies and -march=native do): the kernels keep the bits of
# their references on every CPU. No errno from math functions: lets loops that call sqrt
# vectorize, and changes no result.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(_core PRIVATE -ffp-contract=off -fno-math-errno)
endif()
if(CAMGEO_NATIVE)
  target_compile_options(_core PRIVATE -march=native)
endif()

if(SKBUILD)
  install(TARGETS _core LIBRARY DESTINATION camgeo)
else()
  # A plain CMake build (tools/build_core.sh) writes the module into the source tree.
  set_target_properties(_core PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/src/camgeo")
endif()
