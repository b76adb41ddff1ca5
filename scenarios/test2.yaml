# Paper test 2 (Table 3): a third internal NEKF added to the two of test 1.
# The paper does not state the true T2, Q, R, P0, the reference profile or the controller.
# Our choices (the same in tests 1-4; see the README, "The paper's tests 1-4"):
#  - plant: fmus/TwoMassDrive.fmu, true T2 = 2 T2N, controller designed for T2N;
#  - reference: reversals of +/-1 pu every 1.5 s with 1 s ramps; load steps every 3 s;
#  - speed measurement noise 0.002 pu (seeded);
#  - filters: exact zero-order-hold model (the paper's Euler form is biased by tens of
#    percent against an accurately integrated plant, see tests/test_convergence.py),
#    R = 0.1 (the filters trust their model far more than the measurement: this keeps
#    the members apart for seconds, the regime in which the MNEKF's fusion pays off),
#    a small initial variance 0.003 of 1/T2 and no process noise on it to speak of.
name: test2
description: "Paper test 2 (Table 3): a third internal NEKF added to the two of test 1."
T2N: 0.203
step: 0.005
duration: 12.0
plant:
  fmu: ../fmus/TwoMassDrive.fmu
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
