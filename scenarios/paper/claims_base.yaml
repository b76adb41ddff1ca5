# NOT A SETTING FOR IDENTIFICATION (the slow filters of the paper comparison).
# The paper's estimator configurations side by side on one plant run, the base of the claims
# map (scenarios/claims.yaml, claims72.yaml): the plant, reference, load steps, noise and
# filters of paper/test1_slow.yaml, with the MNEKFs of test 1 (two filters at 6.5 and
# 0.5 T2N), of tests 2, 3, 4 (a third filter at 5, 2 and 3.5 T2N; Tables 1 and 3) and of the
# extended test's n = 4, 5, 6 (Table 5; n = 2 and 3 are test 1's and test 4's sets).
name: claims_base
description: "The estimators of the paper's tests 1-4 and of Table 5 on one plant run (slow filters: a paper comparison)"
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
  - name: test1
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 0.5 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
  - name: test2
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
  - name: test3
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 0.5 T2N, 2 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
  - name: test4
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 0.5 T2N, 3.5 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
  - name: n4
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 4.5 T2N, 2.5 T2N, 0.5 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
  - name: n5
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 5 T2N, 3.5 T2N, 2 T2N, 0.5 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
  - name: n6
    type: MNEKF
    changes: off    # the paper's set-up: every change of the load is announced (resets)
    lost_members: off  # and Eq. (12-13) as the paper has them: no member's weight held
    initial_T2: [6.5 T2N, 5.3 T2N, 4.1 T2N, 2.9 T2N, 1.7 T2N, 0.5 T2N]
    gamma: 1.0e5
    beta: 10
    filter:
      discretisation: zoh
      R: 0.1
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-5, 1.0e-8]
      P0: [1, 1, 1, 1, 0.003]
outputs:
  formats: [csv]
  figures: false
