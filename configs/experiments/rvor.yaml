# The rotatory VOR experiment of Naveros et al. (IROS 2018), as specified in shared/spec/model.md:
# a 1 Hz head rotation for 60 one-second trials, the cerebellum learning to counter-rotate the eyes.
# Run:  build/bin/orchestrator run configs/experiments/rvor.yaml [--seed N] [--out DIR]
# Paths are relative to this file.
experiment:
  name: rvor
  seed: 1
  trials: 60                # spec 1.3: 60 s
  windows_per_trial: 100    # 1 s of 10 ms windows
  window_us: 10000          # spec 1.2: 10 ms barrier
  stimulus_hz: 1.0          # for the per-trial VOR gain and phase (spec 8.2)

brain:
  config: ../brain/cerebellum.yaml

body:
  config: ../body/icub_vor_head.yaml

transport:
  mode: dds                 # dds: brain_server and body_server processes; in-process: one process
  participant_profile: shm  # shm | udp_loopback (configs/dds/vorloop_profiles.xml)
  profiles_xml: ../dds/vorloop_profiles.xml
  domain_id: -1             # -1: derived from the orchestrator's pid
  barrier_timeout_ms: 5000  # a server that does not answer a window within this is reported
  startup_timeout_ms: 20000

# Evaluated at every barrier in this order (spec 1.2: the order does not matter; none reads another's
# output of the same window). Ports are wired by name: joint_state, brain_output -> commands, rates.
transfer_functions:
  - plugin: head_twist        # spec 6.1: neck_yaw velocity target
  - plugin: sensory_activity  # spec 6.2: 100 MF rates from the head state
    params: {device: mf}
  - plugin: error_activity    # spec 6.3: 200 CF rates from the gaze error
    params: {device: cf}
  - plugin: eye_twist         # spec 6.4: eye_version velocity target from the VN read-outs
    params: {agonist_readout: r_ag, antagonist_readout: r_an}

signals:
  head_joint: neck_yaw
  eye_joint: eye_version
  agonist_readout: r_ag
  antagonist_readout: r_an

outputs:
  spikes: true
  figures: true
