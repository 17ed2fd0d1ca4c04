# vorloop_brain_plasticity: the PF→PC and MF→VN long-term plasticity rules (docs/model.md §5).
# plasticity.h is the public API; rule_scaffold.h is internal to these sources (README "Sources").
add_library(vorloop_brain_plasticity STATIC
  tables.cpp        # per-lag tables and the module's look-up tables (docs/model.md §5.4)
  stamp_log.cpp     # OpenWindowList, StampLog
  rule_common.cpp   # parameter / topology checks, pair map, RuleState init and state I/O
  pf_pc.cpp         # PfPcPlasticity (docs/model.md §5.1)
  mf_vn.cpp)        # MfVnPlasticity (docs/model.md §5.2)
add_library(vorloop::brain_plasticity ALIAS vorloop_brain_plasticity)
target_include_directories(vorloop_brain_plasticity PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_features(vorloop_brain_plasticity PUBLIC cxx_std_20)
# vorloop::common for the state I/O (common/state/state_io.h).
target_link_libraries(vorloop_brain_plasticity PUBLIC vorloop::common PRIVATE vorloop::build_flags)
