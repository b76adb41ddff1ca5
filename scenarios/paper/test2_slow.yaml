# NOT A SETTING FOR IDENTIFICATION. This file reproduces a comparison of the paper
# (Table 2 / Table 4) with deliberately slow filters; for identifying a drive start from
# scenarios/identify.yaml or scenarios/identify_recording.yaml.
#
# Paper test 2 (Table 3): a third internal NEKF added to the two of test 1; the slow-filter variant: the members are kept apart for seconds
# (R = 0.1: the filters trust their model far more than the measurement; a small initial
# variance 0.003 of 1/T2; no process noise on it to speak of), the regime in which the
# MNEKF's fusion beats every member (Table 2's ordering). The price is an identification
# that has not settled after 12 s, and the run says so. Plant: fmus/TwoMassDrive.fmu (the
# controller inside the FMU, continuous), true T2 = 2 T2N, controller designed for T2N.
#   cosim paper-tests --variant slow
name: test2_slow
description: "Paper test 2 (Table 3): a third internal NEKF added to the two of test 1 (slow filters: the paper's comparison, not an identification setting)."
T2N: 0.203
step: 0.005
duration: 12.0
plant:
  fmu: ../../fmus/TwoMassDrive.fmu
  parameters:
    T2: 2 T2N
signals:
  speed_reference: {type: reversal, amplitude: 1.0, period: 3.0, start: 0.05, ramp_time: 1.0}
  load_torque: {type: steps, steps: [[1.0, 0.5], [4.0, 0.8], [7.0, 0.3], [10.0, 0.6]]}
noise:
  seed: 1
  std: {w1: 0.002}
estimators:
  - name: MNEKF
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 0.5 T2N, 5 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
outputs:
  formats: [csv, mat]
  figures: true
