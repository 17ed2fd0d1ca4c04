# The rotatory VOR experiment of Naveros et al. (IROS 2018), as described in docs/model.md:
# a 1 Hz head rotation for 60 one-second trials, the cerebellum learning to counter-rotate the eyes.
# Run:  build/bin/orchestrator run configs/experiments/rvor.yaml [--seed N] [--out DIR]
# Paths are relative to this file.
experiment:
  name: rvor
  kind: rvor                # the experiment's observers: VOR metrics, cycles.csv, figures
  seed: 1
  trials: 60                # docs/model.md §1.3: 60 s
  windows_per_trial: 100    # 1 s of 10 ms windows
  window_us: 10000          # docs/model.md §1.2: 10 ms barrier
  stimulus_hz: 1.0          # for the per-trial VOR gain and phase (docs/model.md §8.2)

# Who takes part in a window. launcher: local (a child process on this machine, the default) or
# in-process (inside the orchestrator, no DDS; --in-process sets it for all). The link follows:
# DDS for a process, a direct call in-process. Results are bit-identical either way.
# An optional placement: section pins the orchestrator and the local servers to CPUs (off by
# default; docs/transport.md "CPU placement"); orchestrator run --cpus NAME=LIST does the same.
participants:
  - {name: brain, role: brain, config: ../brain/cerebellum.yaml, launcher: local}
  - {name: body, role: body, config: ../body/icub_vor_head.yaml, launcher: local}

transport:                  # the DDS links
  participant_profile: shm  # shm | udp_loopback (configs/dds/vorloop_profiles.xml)
  profiles_xml: ../dds/vorloop_profiles.xml
  domain_id: -1             # -1: 1 + orchestrator pid % 101 (or --domain N); runs may share one
  barrier_timeout_ms: 5000  # a server that does not answer a window within this is reported
  startup_timeout_ms: 20000

# Evaluated at every barrier in this order (docs/model.md §1.2: the order does not matter; none reads another's
# output of the same window). A port binds by its IDL type to the one participant that publishes
# (inputs: JointState from the body, BrainOutput from the brain) or reads it (outputs: JointCommands
# to the body, DeviceRates to the brain); `bind: {port: participant}` chooses when several could.
transfer_functions:
  - plugin: head_twist        # docs/model.md §6.1: neck_yaw velocity target
  - plugin: sensory_activity  # docs/model.md §6.2: 100 MF rates from the head state
    params: {device: mf}
  - plugin: error_activity    # docs/model.md §6.3: 200 CF rates from the gaze error
    params: {device: cf}
  - plugin: eye_twist         # docs/model.md §6.4: eye_version velocity target from the VN read-outs
    params: {agonist_readout: r_ag, antagonist_readout: r_an}

signals:
  head_joint: neck_yaw
  eye_joint: eye_version
  agonist_readout: r_ag
  antagonist_readout: r_an

outputs:
  spikes: true
  figures: true
