# Identify T2 on a drive as a laboratory bench has it: the template's estimator, untouched, on a
# plant with the effects Eq. 1-3 leave out, each at a plausible value, and a speed measured by an
# encoder a sample late. It shows what the filters make of a real bench; the effects are the
# bench plant's parameters (fmus/TwoMassBench.fmu, modelica/TwoMassDrive/BenchPlant.mo), each
# off at 0, so that any one can be studied alone (--set plant.parameters.Tq=0 ...).
#
# The effects, and why these values:
#  - Tq: 1 ms, the current loop of an industrial servo drive (a torque bandwidth near 160 Hz);
#    the log holds the command me, the motor produces it 1 ms late;
#  - Fc, Fv: 0.02 pu of Coulomb and 0.01 pu/pu of viscous friction on the motor side (bearings,
#    seals, a fan), a few percent of the rated torque;
#  - phi_b: backlash of 2 % of the shaft's twist at rated torque (a coupling's play);
#  - ripple: 2 % of the rated torque at the 6th harmonic of the motor's revolution (a
#    three-phase machine's cogging and current ripple);
#  - sensors.w1: an incremental encoder of 2048 lines counted on all four edges (8192 counts a
#    revolution) at 1500 rpm rated, differenced over each 5 ms sample, and read one sample late
#    (a logger or a fieldbus that delivers the speed of the sample before).
# The filters take what sensors.w1 declares (the encoder's mean speed over the sample, the
# sample of delay: estimators.inputs); the current loop they are not told of here. Tell them
# with filter.torque_lag: 0.001 under the estimator, or let them find it (torque_lag: auto; a
# delay you do not know: filter.delay: auto; "Identifying your drive" in the docs).
# What to change for your own bench: the plant's parameters as measured (or the datasheet's),
# the encoder's counts and the rated speed, the delay your logger adds.
name: bench
description: "Identification of T2 on a bench-like drive: a current loop, friction, backlash, ripple and an encoder"
T2N: 0.203
step: 0.005
duration: 8.0
plant:
  fmu: ../fmus/TwoMassBench.fmu
  parameters: {T2: 3 T2N, Tq: 0.001, Fc: 0.02, Fv: 0.01, phi_b: 0.02, ripple: 0.02, ripple_harmonic: 6,
               speed_base_rpm: 1500}
  inputs: {me: me, mL: load_torque}
  outputs: {w1: w1, w2: w2, ms: ms, phi1: phi1}
components:
  - name: controller
    fmu: ../fmus/TwoMassController.fmu
    inputs: {wRef: speed_reference, w1: w1, w2: w2, ms: ms}
    outputs: {me: me}
order: [plant, controller]
signals:
  speed_reference: {type: reversal, amplitude: 1.0, period: 3.0, start: 0.05, ramp_time: 0.5}
  load_torque: {type: steps, steps: [[1.0, 0.4], [3.5, 0.7], [6.0, 0.2]]}
sensors:
  w1:
    encoder: {counts_per_rev: 8192, speed_base_rpm: 1500, angle: phi1}   # speed = count difference / Ts
    delay: 1                                                              # samples
noise:
  seed: 7
estimators:
  - name: MNEKF
    type: MNEKF
    initial_T2: [6.5 T2N, 2 T2N, 0.5 T2N]   # span the loads you expect
outputs:
  formats: [csv]
  figures: true
