# Identify T2 from a recorded bench log: the template to start from.
# The filter settings are left to the defaults, which are for identification; R is read off
# the recorded speed (R: auto, the default: the variance of its white noise, estimated from
# its fifth differences, see estimators.noise). The log here, data/bench_log.csv, is a
# simulated bench run (tests/synthetic.py writes it; true T2 = 3 T2N).
#
# What to change for your own log:
#  - plant.recording: your CSV (header row) or MAT file (one variable per column, or a
#    dSPACE ControlDesk recording: X.Data the time, Y(i).Name / Y(i).Data the signals).
#  - plant.columns: which column plays which role (a role left out is read from the column
#    of its own name; a column named here that the file lacks is an error listing those it has):
#      time         s, sampled every `step` seconds
#      me           the electromagnetic torque (pu) the drive held over each sample: the
#                   torque reference of a drive with a fast torque loop
#      w1           the motor speed (pu). With w1_measured also given, the true one (for the
#                   errors); without it, the measurement itself.
#      w1_measured  the measured motor speed (pu) the estimators see
#      w2, ms, mL   true load speed, shaft torque, load torque where known (scoring only)
#      T2           a column of the true T2 (s), where known
#  - plant.T2: the true T2 if you know it (scoring only; leave it out otherwise).
#  - duration: left out, the whole recording is replayed.
#  - noise: a recording's measurements carry their own noise; none is added unless you set
#    noise.add_to_recording: true (to study a noisier sensor).
#  - T2N, and filter T1/Tc when your motor and shaft differ from 0.203 s and 0.0026 s.
#  - how the speed was measured and the torque applied, for the filters to take into account:
#    sensors: {w1: {encoder: {counts_per_rev: 8192, speed_base_rpm: 1500}, delay: 1}} for a speed
#    from an encoder's counts that the logger holds a sample late; filter: {torque_lag: 0.001}
#    under the estimator for a current loop of 1 ms between me and the motor's torque. Not
#    known: filter: {delay: auto, torque_lag: auto} finds them from the data (see "Identifying
#    your drive"; declare an encoder all the same, its half sample looks like a lag).
name: identify_recording
description: "Identification of T2 from a bench log with the default filter settings"
T2N: 0.203
step: 0.005
plant:
  recording: data/bench_log.csv
  columns:
    time: t_s
    me: torque_ref_pu
    w1: speed_motor_pu
    w1_measured: speed_motor_meas_pu
    w2: speed_load_pu
    mL: load_torque_pu
  T2: 3 T2N
estimators:
  - name: MNEKF
    type: MNEKF
    initial_T2: [6.5 T2N, 2 T2N, 0.5 T2N]
    # identify: [T2, Tc]      # the shaft's Tc too, where it is not known to a few percent (what
    #                         # each costs in T2's error: docs, "Identifying your drive")
    # identify: [T1, T2, Tc]  # the motor's T1 too, where the datasheet leaves out the coupling
outputs:
  formats: [csv]
  figures: true
