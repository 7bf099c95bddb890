# Python tests of the trainer (python/tongs_train), run with Debian's interpreter (numpy, torch,
# pytest). They call the `tongs` binary for --check-export and datagen; include this file from
# tests/CMakeLists.txt with add_subdirectory(python) after the tools target exists.
find_program(TONGS_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(TONGS_SYSTEM_PYTHON)
  # The same-host GPD timing script's parser (needs no GPD: its printed lines are in the test).
  add_test(NAME python_gpd_anchor
           COMMAND ${TONGS_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/test_gpd_anchor.py)
  set_tests_properties(python_gpd_anchor PROPERTIES LABELS "python" TIMEOUT 120)
endif()
if(TONGS_SYSTEM_PYTHON AND TARGET tongs)
  add_test(NAME python_train
           COMMAND ${TONGS_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/test_train_export.py)
  set_tests_properties(python_train PROPERTIES
    LABELS "python;train"
    TIMEOUT 900
    ENVIRONMENT "TONGS_BIN=$<TARGET_FILE:tongs>;PYTHONPATH=${PROJECT_SOURCE_DIR}/python")
endif()
