# A second, minimal experiment: the iCub head alone (no brain, no learning) follows head_twist's
# 1 Hz sine velocity target. The loop is the same as for the r-VOR; only the participants, the
# TFs and the experiment's observers (kind: tracking, orchestrator/experiments/tracking.cpp)
# differ. Per trial: RMS of the joint velocity against the command of the window before
# (tracking.csv).
# Run:  build/bin/orchestrator run configs/experiments/sine_tracking.yaml [--in-process]
experiment:
  name: sine_tracking
  kind: tracking
  seed: 1
  trials: 5
  windows_per_trial: 100    # 1 s of 10 ms windows
  window_us: 10000
  stimulus_hz: 1.0

participants:
  - {name: body, role: body, config: ../body/icub_vor_head.yaml}

transport:
  participant_profile: shm
  profiles_xml: ../dds/vorloop_profiles.xml
  domain_id: -1
  barrier_timeout_ms: 5000
  startup_timeout_ms: 20000

transfer_functions:
  - plugin: head_twist      # docs/model.md §6.1: neck_yaw velocity target (1 Hz sine)

signals:
  tracking_joint: neck_yaw

outputs:
  figures: false
