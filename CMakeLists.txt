# pywinch: C++ plant core, generated CAN codecs, pybind11 module and the winch-plant executable.
cmake_minimum_required(VERSION 3.20)
project(pywinch VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(PYWINCH_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

# Any SUNDIALS 6.x or 7.x, located through SUNDIALS_ROOT (tools/build-sundials.sh builds an
# optimised, static CVODE; Debian's libsundials-dev works too but is compiled without -O).
# No version range in find_package: Debian's version file rejects ranges, so check the major here.
find_package(SUNDIALS REQUIRED CONFIG)
string(REGEX MATCH "^[0-9]+" PYWINCH_SUNDIALS_MAJOR "${SUNDIALS_VERSION}")
if(NOT PYWINCH_SUNDIALS_MAJOR MATCHES "^(6|7)$")
  message(FATAL_ERROR "pywinch needs SUNDIALS 6.x or 7.x, found ${SUNDIALS_VERSION} in ${SUNDIALS_DIR}")
endif()
message(STATUS "SUNDIALS ${SUNDIALS_VERSION} from ${SUNDIALS_DIR}")
# Static libraries first (the default route builds only those), then whatever the install has.
unset(PYWINCH_SUNDIALS_LIBS)
foreach(_suffix "_static" "" "_shared")
  if(TARGET SUNDIALS::cvode${_suffix})
    set(PYWINCH_SUNDIALS_LIBS SUNDIALS::cvode${_suffix})
    if(TARGET SUNDIALS::core${_suffix})  # SUNDIALS 7 splits the core out
      list(APPEND PYWINCH_SUNDIALS_LIBS SUNDIALS::core${_suffix})
    endif()
    break()
  endif()
endforeach()
if(NOT PYWINCH_SUNDIALS_LIBS)
  message(FATAL_ERROR "SUNDIALS at ${SUNDIALS_DIR} has no CVODE target")
endif()

# ---- CAN codecs, generated from the one bus contract -------------------------------------
set(PYWINCH_DBC ${CMAKE_CURRENT_SOURCE_DIR}/dbc/winch.dbc)
set(PYWINCH_GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated)
add_custom_command(
  OUTPUT ${PYWINCH_GEN_DIR}/winch.c ${PYWINCH_GEN_DIR}/winch.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${PYWINCH_GEN_DIR}
  COMMAND ${Python_EXECUTABLE} -m cantools generate_c_source --use-round
          --database-name winch -o ${PYWINCH_GEN_DIR} ${PYWINCH_DBC}
  DEPENDS ${PYWINCH_DBC}
  COMMENT "cantools generate_c_source --use-round dbc/winch.dbc"
  VERBATIM)
# The codec table and the contract's names (can/contract.hpp: message, signal and node
# names, VAL_ enums, counter widths); pywinch/contract.py comes from the same tool.
add_custom_command(
  OUTPUT ${PYWINCH_GEN_DIR}/codec_table.cpp ${PYWINCH_GEN_DIR}/can/contract.hpp
  COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_codec_table.py
          ${PYWINCH_DBC} ${PYWINCH_GEN_DIR}/codec_table.cpp
          --header ${PYWINCH_GEN_DIR}/can/contract.hpp
  DEPENDS ${PYWINCH_DBC} ${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_codec_table.py
          ${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_contract.py
  COMMENT "codec table and contract names from dbc/winch.dbc"
  VERBATIM)

add_library(winch_dbc_codec STATIC ${PYWINCH_GEN_DIR}/winch.c)
target_include_directories(winch_dbc_codec PUBLIC ${PYWINCH_GEN_DIR})
set_target_properties(winch_dbc_codec PROPERTIES C_STANDARD 99)

add_library(winch_can STATIC
  ${PYWINCH_GEN_DIR}/codec_table.cpp
  ${PYWINCH_GEN_DIR}/can/contract.hpp
  cpp/can/codec_table.cpp
  cpp/can/socketcan.cpp)
target_include_directories(winch_can PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
target_link_libraries(winch_can PUBLIC winch_dbc_codec)
target_compile_options(winch_can PRIVATE ${PYWINCH_WARNINGS})

# ---- simulation core ----------------------------------------------------------------------
add_library(winch_sim STATIC
  cpp/sim/cvode_integrator.cpp)
target_include_directories(winch_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
target_link_libraries(winch_sim PUBLIC Eigen3::Eigen ${PYWINCH_SUNDIALS_LIBS})
target_compile_options(winch_sim PRIVATE ${PYWINCH_WARNINGS})

# ---- the winch plant: one file per physical component, assembled in cpp/sim --------------
add_library(winch_plant STATIC
  cpp/plant/params.cpp
  cpp/plant/bearing.cpp
  cpp/plant/faults.cpp
  cpp/plant/profile.cpp
  cpp/plant/scenario.cpp
  cpp/plant/sensors.cpp
  cpp/sim/winch_model.cpp
  cpp/sim/hil_node.cpp)
target_include_directories(winch_plant PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp)
target_link_libraries(winch_plant PUBLIC winch_sim winch_can)
target_compile_options(winch_plant PRIVATE ${PYWINCH_WARNINGS})
# The scenario parser (cpp/plant/scenario.cpp, shared by winch-plant and the Python module):
# toml++ 3 (Debian libtomlplusplus-dev), compiled header-only into this library so that
# neither _core nor winch-plant needs the shared libtomlplusplus at run time.
find_package(tomlplusplus 3 REQUIRED)
get_target_property(PYWINCH_TOMLPP_INCLUDE tomlplusplus::tomlplusplus INTERFACE_INCLUDE_DIRECTORIES)
target_include_directories(winch_plant SYSTEM PRIVATE ${PYWINCH_TOMLPP_INCLUDE})
set_source_files_properties(cpp/plant/scenario.cpp PROPERTIES
  COMPILE_DEFINITIONS "TOML_HEADER_ONLY=1;TOML_EXCEPTIONS=1")

# ---- build id: which sources and toolchain this _core was built from ---------------------
# A hash of every C++ source, the bus contract and the code generators, with the compiler,
# build type and SUNDIALS version: two builds with the same id run the same plant and codecs
# (pywinch.executor checks it on every worker before a campaign). Every input is a configure
# dependency, so an edited source re-runs the hash.
file(GLOB_RECURSE PYWINCH_ID_INPUTS CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/cpp/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/cpp/*.hpp)
list(SORT PYWINCH_ID_INPUTS)
list(APPEND PYWINCH_ID_INPUTS ${PYWINCH_DBC} ${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_codec_table.py
  ${CMAKE_CURRENT_SOURCE_DIR}/tools/gen_contract.py ${CMAKE_CURRENT_SOURCE_DIR}/CMakeLists.txt)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PYWINCH_ID_INPUTS})
set(PYWINCH_ID_TEXT "${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION} ${CMAKE_BUILD_TYPE} SUNDIALS ${SUNDIALS_VERSION}")
foreach(_input IN LISTS PYWINCH_ID_INPUTS)
  file(SHA256 ${_input} _hash)
  file(RELATIVE_PATH _rel ${CMAKE_CURRENT_SOURCE_DIR} ${_input})
  string(APPEND PYWINCH_ID_TEXT "\n${_rel} ${_hash}")
endforeach()
string(SHA256 PYWINCH_ID_HASH "${PYWINCH_ID_TEXT}")
string(SUBSTRING ${PYWINCH_ID_HASH} 0 16 PYWINCH_BUILD_ID)
message(STATUS "pywinch _core build id ${PYWINCH_BUILD_ID}")

# ---- pybind11 module (thin) ---------------------------------------------------------------
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG REQUIRED)
pybind11_add_module(_core MODULE cpp/bindings/module.cpp cpp/bindings/spec_bindings.cpp
  cpp/bindings/plant_bindings.cpp cpp/bindings/node_bindings.cpp)
target_link_libraries(_core PRIVATE winch_plant)
target_compile_options(_core PRIVATE ${PYWINCH_WARNINGS})
target_compile_definitions(_core PRIVATE PYWINCH_VERSION="${PROJECT_VERSION}"
  PYWINCH_BUILD_ID="${PYWINCH_BUILD_ID}")

# ---- winch-plant executable ---------------------------------------------------------------
add_executable(winch-plant cpp/app/winch_plant.cpp)
target_link_libraries(winch-plant PRIVATE winch_plant)
target_compile_options(winch-plant PRIVATE ${PYWINCH_WARNINGS})
target_compile_definitions(winch-plant PRIVATE PYWINCH_VERSION="${PROJECT_VERSION}")

install(TARGETS _core LIBRARY DESTINATION pywinch)
if(DEFINED SKBUILD_SCRIPTS_DIR)
  install(TARGETS winch-plant RUNTIME DESTINATION ${SKBUILD_SCRIPTS_DIR})
else()
  install(TARGETS winch-plant RUNTIME DESTINATION bin)
endif()
