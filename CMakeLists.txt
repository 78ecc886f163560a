cmake_minimum_required(VERSION 3.25)
project(touchdown VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  # Paths relative to the source tree (and no build-directory hash), so a
  # fresh clone elsewhere, as CI makes, hits the objects this machine has built.
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR} CCACHE_NOHASHDIR=1
      ${CCACHE_PROGRAM})
endif()

add_compile_options(-Wall -Wextra)
# Lets GCC if-convert (and so vectorise) loops with floating-point compares;
# nothing here relies on FP exceptions, and NaN semantics are kept (unlike -ffast-math).
add_compile_options(-fno-trapping-math)
# Portable x86-64 by default; e.g. -DTOUCHDOWN_MARCH=x86-64-v3 (AVX2) for the vision computer.
set(TOUCHDOWN_MARCH "" CACHE STRING "Target ISA for -march (empty = portable x86-64)")
if(TOUCHDOWN_MARCH)
  add_compile_options(-march=${TOUCHDOWN_MARCH})
endif()
set(TOUCHDOWN_SANITIZE "" CACHE STRING "Sanitizer build: address (ASan+UBSan) or thread (TSan)")
if(TOUCHDOWN_SANITIZE STREQUAL "address")
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(TOUCHDOWN_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread)
  add_link_options(-fsanitize=thread)
elseif(NOT TOUCHDOWN_SANITIZE STREQUAL "")
  message(FATAL_ERROR "TOUCHDOWN_SANITIZE must be 'address' or 'thread', not '${TOUCHDOWN_SANITIZE}'")
endif()

option(TOUCHDOWN_FUZZ "Build the libFuzzer targets (clang; see make fuzz)" OFF)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
# A vehicle daemon installs as a system package (make package): /usr, so /etc/touchdown.
if(CMAKE_INSTALL_PREFIX_INITIALIZED_TO_DEFAULT)
  set(CMAKE_INSTALL_PREFIX /usr CACHE PATH "Install prefix" FORCE)
endif()
include(GNUInstallDirs)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs calib3d video features2d)
find_package(GDAL REQUIRED)
list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(GeographicLib REQUIRED)
find_package(yaml-cpp REQUIRED)
# CLI11 (libcli11-dev): header-only, the command-line parser (daemon/commands/cli_args.cc only).
find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)  # SHA-256 for MAVLink 2 signing
find_package(Boost 1.74 REQUIRED)  # header-only: Asio (serial link)
find_package(glog REQUIRED)
find_package(Ceres REQUIRED)  # motion stamping (sliding-window bundle adjustment)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
# Live cameras (touchdownd flight mode). Optional so the rest builds anywhere;
# scripts/install-deps installs both, and a build without one says so when a
# config asks for it.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS IMPORTED_TARGET aravis-0.8)
pkg_check_modules(DC1394 IMPORTED_TARGET libdc1394-2)
include(GoogleTest)
enable_testing()

# Shared reference data (../shared beside the checkout); tests skip when absent.
get_filename_component(TOUCHDOWN_SHARED_DIR_DEFAULT "${PROJECT_SOURCE_DIR}/../shared" ABSOLUTE)
set(TOUCHDOWN_SHARED_DIR "${TOUCHDOWN_SHARED_DIR_DEFAULT}" CACHE PATH "Read-only shared reference data")

# touchdown_library(NAME SOURCES ... DEPS ... [PRIVATE_DEPS ...]): one library per
# component folder. DEPS are what its headers expose (consumers get them too);
# PRIVATE_DEPS what only its sources use (GDAL, Ceres, yaml-cpp behind small
# headers): linked, but their headers and flags do not spread to consumers.
function(touchdown_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
  if(ARG_PRIVATE_DEPS)
    target_link_libraries(${name} PRIVATE ${ARG_PRIVATE_DEPS})
  endif()
endfunction()

# touchdown_test(NAME SOURCES ... DEPS ...): a GoogleTest binary, one ctest entry per test.
# PROPERTIES are ctest properties for every test of the binary (e.g. RESOURCE_LOCK).
function(touchdown_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PROPERTIES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gmock GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    TOUCHDOWN_SHARED_DIR="${TOUCHDOWN_SHARED_DIR}"
    TOUCHDOWN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    TOUCHDOWN_BINARY_DIR="${CMAKE_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 30
    PROPERTIES ENVIRONMENT "TOUCHDOWN_SHARED_DIR=${TOUCHDOWN_SHARED_DIR}" ${ARG_PROPERTIES})
endfunction()

# touchdown_benchmark(NAME SOURCES ... DEPS ...): Google Benchmark binary (make bench).
function(touchdown_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} benchmark::benchmark_main)
endfunction()

foreach(dir modules map planner calib sim daemon tests)
  if(EXISTS ${PROJECT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# Install rules and the Debian package (issue 23): `make package` builds build/touchdown_VERSION_ARCH.deb
# with both tools, their man pages, config/ as /etc/touchdown (conffiles), the hardened systemd unit, and
# maintainer scripts that create the `touchdown` system user. tests/package_check.sh checks it.
install(TARGETS touchdown touchdownd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set(TOUCHDOWN_CONFDIR ${CMAKE_INSTALL_FULL_SYSCONFDIR}/touchdown)
file(GLOB TOUCHDOWN_CONFIGS RELATIVE ${PROJECT_SOURCE_DIR}/config ${PROJECT_SOURCE_DIR}/config/*.yaml ${PROJECT_SOURCE_DIR}/config/worlds/*.yaml)
foreach(c ${TOUCHDOWN_CONFIGS})
  get_filename_component(sub ${c} DIRECTORY)
  install(FILES config/${c} DESTINATION ${TOUCHDOWN_CONFDIR}/${sub})
  string(APPEND TOUCHDOWN_CONFFILES "${TOUCHDOWN_CONFDIR}/${c}\n")
endforeach()
install(FILES config/touchdownd.service DESTINATION ${CMAKE_INSTALL_PREFIX}/lib/systemd/system)
install(FILES README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
# Man pages from each tool's own --help (help2man, Debian's help2man); without it, none are built.
find_program(HELP2MAN help2man)
if(HELP2MAN)
  set(man_pages)
  foreach(tool touchdown touchdownd)
    set(page ${CMAKE_BINARY_DIR}/man/${tool}.1)
    if(tool STREQUAL touchdown)
      set(what "map terrain, evaluate, calibrate, render and replay for the touchdown landing daemon")
    else()
      set(what "onboard vision-based landing daemon (terrain mapping, landing-site selection, planner)")
    endif()
    add_custom_command(OUTPUT ${page}.gz
      COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/man
      COMMAND ${HELP2MAN} --no-info --no-discard-stderr --version-string=${PROJECT_VERSION} --name=${what} --output=${page} $<TARGET_FILE:${tool}>
      COMMAND gzip -9nf ${page}
      DEPENDS ${tool} VERBATIM)
    list(APPEND man_pages ${page}.gz)
  endforeach()
  add_custom_target(man ALL DEPENDS ${man_pages})
  install(FILES ${man_pages} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
else()
  message(STATUS "help2man not found: no man pages (scripts/install-deps installs it)")
endif()
file(WRITE ${CMAKE_BINARY_DIR}/package/conffiles "${TOUCHDOWN_CONFFILES}")
foreach(script postinst prerm postrm)
  configure_file(config/package/${script} ${CMAKE_BINARY_DIR}/package/${script} COPYONLY)
endforeach()
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME touchdown)
set(CPACK_PACKAGE_VENDOR "touchdown")
set(CPACK_PACKAGE_CONTACT "touchdown developers <touchdown@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Vision-based landing for unmanned helicopters: terrain mapping, site selection, planner")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    "${CMAKE_BINARY_DIR}/package/conffiles;${CMAKE_BINARY_DIR}/package/postinst;${CMAKE_BINARY_DIR}/package/prerm;${CMAKE_BINARY_DIR}/package/postrm")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
set(CPACK_STRIP_FILES ON)
include(CPack)
