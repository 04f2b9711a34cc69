# The Python module gfm (docs/python.md): python/gfm/ (the package) and its compiled part
# gfm._gfm (python/src/), linked with the layers' static libraries. Built into
# build/python/gfm/, so that PYTHONPATH=build/python makes `import gfm` work; pip install .
# (scikit-build-core, pyproject.toml) installs the same two into site-packages.

# The interpreter: the one given (-DPython_EXECUTABLE=...) or scikit-build-core's; else the
# system's /usr/bin/python3, the interpreter of Debian's pybind11 and numpy packages, before
# any other python3 on PATH (a pyenv or conda shim would be a different installation).
if(NOT DEFINED Python_EXECUTABLE AND NOT SKBUILD AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter of the module gfm")
endif()
find_package(Python 3.8 REQUIRED COMPONENTS Interpreter Development.Module)
# pybind11 from Python's own packages when it has them (pip's pybind11 in an isolated build),
# else pybind11's CMake package (Debian's pybind11-dev).
if(NOT DEFINED pybind11_DIR)
  execute_process(COMMAND ${Python_EXECUTABLE} -m pybind11 --cmakedir OUTPUT_VARIABLE pybind11_cmake_dir
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(pybind11_cmake_dir)
    set(pybind11_DIR ${pybind11_cmake_dir})
  endif()
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.10 CONFIG REQUIRED)
message(STATUS "Python module gfm: ${Python_EXECUTABLE} (Python ${Python_VERSION}), pybind11 ${pybind11_VERSION}")

file(GLOB module_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# NO_EXTRAS: no link-time optimization (the libraries are not built for it); stripped below.
pybind11_add_module(_gfm MODULE NO_EXTRAS ${module_sources})
# gfm brings gfm_flags (the warnings and the -march that Eigen's alignment depends on: the
# module passes Eigen objects to and from the library).
target_link_libraries(_gfm PRIVATE gfm)
target_include_directories(_gfm PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_definitions(_gfm PRIVATE GFM_VERSION="${PROJECT_VERSION}")
string(TOUPPER "${CMAKE_BUILD_TYPE}" module_build_type)
if(NOT module_build_type MATCHES "DEBUG|RELWITHDEBINFO")
  pybind11_strip(_gfm)
endif()
set(package_dir ${PROJECT_BINARY_DIR}/python/gfm)
set_target_properties(_gfm PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${package_dir})
file(GLOB package_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gfm/*.py)
foreach(file ${package_files})
  get_filename_component(name ${file} NAME)
  configure_file(${file} ${package_dir}/${name} COPYONLY)
endforeach()

if(SKBUILD)
  # The wheel: the package folder in site-packages (pyproject.toml installs this component only).
  install(TARGETS _gfm LIBRARY DESTINATION gfm COMPONENT python)
  install(FILES ${package_files} DESTINATION gfm COMPONENT python)
endif()

# The pytest suite (python/tests/), one ctest test of the default suite (label fast). It needs
# numpy and pytest in the module's interpreter; the tools' folder lets it train a tiny model.
if(GFM_BUILD_TESTS)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import numpy, pytest" RESULT_VARIABLE no_pytest
                  OUTPUT_QUIET ERROR_QUIET)
  if(no_pytest)
    message(WARNING "${Python_EXECUTABLE} has no numpy or pytest: the Python tests are not registered "
                    "(Debian: apt-get install python3-numpy python3-pytest)")
  else()
    add_test(NAME Python.Pytest
             COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(Python.Pytest PROPERTIES LABELS fast ENVIRONMENT
      "PYTHONPATH=${PROJECT_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1;GFM_APP_DIR=$<TARGET_FILE_DIR:gfm-match>")
  endif()
endif()
