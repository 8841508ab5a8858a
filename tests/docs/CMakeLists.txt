# doc_citations: the tree cites no document it does not contain (a design or reference note from
# outside, a docs page or a numbered section that does not exist, a broken relative Markdown link).
# doc_citations_self_test: the checker finds each bad citation of a small tree and no good one.
# module_layers: no core module includes a higher one's header, another module's private header
# or (below nn) LibTorch, and nothing outside core includes core/src (docs/architecture.md §5);
# module_layers_self_test: that checker on a small tree of known breaks.
# module_include_roots: the build enforces the layers: with each core module's own compile flags,
# its own and lower modules' headers preprocess and every higher module's header is missing.
# They read source text only, so they run once, in the Release tree, not in the sanitizer trees.
if(NOT POSEVOTE_SANITIZE AND NOT POSEVOTE_TSAN)
  set(check ${CMAKE_CURRENT_SOURCE_DIR}/check_citations.py)
  add_test(NAME doc_citations_self_test
    COMMAND ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1 /usr/bin/python3 ${check} --self-test)
  add_test(NAME doc_citations
    COMMAND ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1 /usr/bin/python3 ${check} ${PROJECT_SOURCE_DIR})
  set(layers ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.py)
  add_test(NAME module_layers_self_test
    COMMAND ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1 /usr/bin/python3 ${layers} --self-test)
  add_test(NAME module_layers
    COMMAND ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1 /usr/bin/python3 ${layers} ${PROJECT_SOURCE_DIR})
  add_test(NAME module_include_roots
    COMMAND ${CMAKE_COMMAND} -E env PYTHONDONTWRITEBYTECODE=1 /usr/bin/python3 ${layers}
      --include-roots ${PROJECT_BINARY_DIR}/compile_commands.json)
endif()
