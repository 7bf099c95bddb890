# The tongs CLI as a user meets it: exit codes, one-line errors, thread-count independence.
if(TARGET tongs)
  get_filename_component(_shared ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)
  set(_krylon ${_shared}/data/clouds/krylon.pcd)
  foreach(case truncated_file missing_file bad_flag unknown_config_key config_dump threads_identical bench_and_trace eval_shard_merge_replay eval_bad_variant)
    # -D definitions must precede -P in script mode.
    add_test(NAME cli.${case}
             COMMAND ${CMAKE_COMMAND} -DCASE=${case} -DTONGS=$<TARGET_FILE:tongs> -DWORK=${CMAKE_CURRENT_BINARY_DIR}
                     -DKRYLON=${_krylon} -P ${CMAKE_CURRENT_SOURCE_DIR}/run_cli.cmake)
    set_tests_properties(cli.${case} PROPERTIES LABELS "cli" TIMEOUT 300)
  endforeach()
endif()
