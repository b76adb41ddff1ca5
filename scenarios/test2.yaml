# Paper test 2 (Table 3): a third internal NEKF added to the two of test 1.
# The paper does not state the true T2, Q, R, P0, the reference profile or the controller.
# Our choices (the same in tests 1-4; see the documentation, "The paper's tests 1-4"):
#  - plant: fmus/TwoMassPlant.fmu with the state controller fmus/TwoMassController.fmu
#    sampled every 5 ms (the torque held over each sample, as a digital drive holds it),
#    true T2 = 2 T2N, controller designed for T2N;
#  - reference: reversals of +/-1 pu every 1.5 s with 1 s ramps; load steps every 3 s;
#  - speed measurement noise 0.002 pu (seeded);
#  - filters: the identification settings (the defaults of estimators.FilterConfig, written
#    out): exact zero-order-hold model, R from the declared noise, Q and P0 as documented
#    there. The fused T2 settles within a few percent of the truth in about 2 s.
# The slow-filter variant that shows the paper's Table 2 ordering: scenarios/paper/test2_slow.yaml.
name: test2
description: "Paper test 2 (Table 3): a third internal NEKF added to the two of test 1."
T2N: 0.203
step: 0.005
duration: 12.0
plant:
  fmu: ../fmus/TwoMassPlant.fmu
  parameters: {T2: 2 T2N}
  inputs: {me: me, mL: load_torque}
  outputs: {w1: w1, w2: w2, ms: ms}
components:
  - name: controller
    fmu: ../fmus/TwoMassController.fmu
    inputs: {wRef: speed_reference, w1: w1, w2: w2, ms: ms}
    outputs: {me: me}
order: [plant, controller]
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
      R: auto
      Q: [1.0e-8, 1.0e-8, 1.0e-4, 1.0e-3, 1.0e-6]
      P0: [1, 1, 1, 0.01, 25]
outputs:
  formats: [csv, mat]
  figures: true
