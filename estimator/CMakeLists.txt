# The DCM estimator: a C99 library built in double (dcm64) and single (dcm32) precision, its
# C unit tests, and the CPython modules estimator._dcm64 / estimator._dcm32.

set(DCM_SOURCES c/dcm.c c/dcm_iron.c c/dcm_rotation.c)
set(DCM_WARNINGS -Wall -Wextra -pedantic -Werror)

find_library(DCM_LIBM m)

# Speed matters (the bench replays millions of samples): optimise even when no build type is
# given (scikit-build-core and `make c-test` give Release, -O3), and link-time optimise the
# Python modules so the core's small functions inline into the replay loop.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(DCM_DEFAULT_OPT -O2)
endif()
# The core never reads errno: without this, every sqrt carries a check and a libm call for
# the errno a negative argument would set. Nor does it trap on floating-point exceptions:
# without -fno-trapping-math GCC keeps a comparison's select a branch, and the Euler angles'
# atan2 (dcm_rotation.c) is not vectorised.
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  list(APPEND DCM_DEFAULT_OPT -fno-math-errno -fno-trapping-math)
endif()
include(CheckIPOSupported)
check_ipo_supported(RESULT DCM_IPO OUTPUT DCM_IPO_MESSAGE LANGUAGES C)

foreach(bits 64 32)
  add_library(dcm${bits} STATIC ${DCM_SOURCES})
  target_include_directories(dcm${bits} PUBLIC c)
  target_compile_options(dcm${bits} PRIVATE ${DCM_WARNINGS} ${DCM_DEFAULT_OPT})
  set_target_properties(dcm${bits} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
                                              POSITION_INDEPENDENT_CODE ON C_VISIBILITY_PRESET hidden)
  if(DCM_IPO)
    set_target_properties(dcm${bits} PROPERTIES INTERPROCEDURAL_OPTIMIZATION ON)
  endif()
  if(bits EQUAL 32)
    target_compile_definitions(dcm${bits} PUBLIC DCM_SINGLE_PRECISION)
  endif()
  if(DCM_LIBM)
    target_link_libraries(dcm${bits} PUBLIC ${DCM_LIBM})
  endif()
endforeach()

if(DCM_BUILD_TESTS)
  enable_testing()
  foreach(bits 64 32)
    add_executable(test_dcm${bits} c/tests/test_dcm.c)
    target_link_libraries(test_dcm${bits} PRIVATE dcm${bits})
    target_compile_options(test_dcm${bits} PRIVATE ${DCM_WARNINGS})
    set_target_properties(test_dcm${bits} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
    add_test(NAME dcm${bits} COMMAND test_dcm${bits})
  endforeach()
endif()

if(DCM_BUILD_PYTHON)
  find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
  foreach(bits 64 32)
    Python_add_library(_dcm${bits} MODULE WITH_SOABI c/dcm_python.c)
    target_link_libraries(_dcm${bits} PRIVATE dcm${bits})
    target_compile_options(_dcm${bits} PRIVATE -Wall -Wextra -Werror ${DCM_DEFAULT_OPT})
    set_target_properties(_dcm${bits} PROPERTIES C_VISIBILITY_PRESET hidden)
    if(DCM_IPO)
      set_target_properties(_dcm${bits} PROPERTIES INTERPROCEDURAL_OPTIMIZATION ON)
    endif()
    install(TARGETS _dcm${bits} DESTINATION estimator)
  endforeach()
endif()
