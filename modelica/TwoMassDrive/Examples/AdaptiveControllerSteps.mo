within TwoMassDrive.Examples;
model AdaptiveControllerSteps "The adaptive controller alone, its inputs and its identified T2 stepped"
  AdaptiveStateController controller "Adaptive speed controller";
equation
  controller.wRef = if time < 0.1 then 0 elseif time < 1.0 then 0.5 else -0.3;
  controller.w1 = if time < 0.2 then 0 elseif time < 0.7 then 0.4 else 0.45;
  controller.w2 = if time < 0.25 then 0 elseif time < 0.8 then 0.35 else 0.5;
  controller.ms = if time < 0.3 then 0 elseif time < 1.2 then 0.6 else -0.2;
  controller.mL = if time < 0.5 then 0 else 0.4;
  controller.T2Hat = if time < 0.4 then 0.203 elseif time < 0.9 then 0.609 elseif time < 1.3 then 0.0203 else 2.03;
  annotation (
    experiment(StartTime = 0, StopTime = 2, Interval = 0.005),
    Documentation(info = "<html>
<p>The <a href=\"modelica://TwoMassDrive.AdaptiveStateController\">AdaptiveStateController</a>
with every input a step function of time: the identified T2 moves from T2N to 3 T2N, to 0.1 T2N
(below the design interval: the controller uses 0.5 T2N) and to 10 T2N (above it: 6.5 T2N),
while the speed and torque inputs step, the torque limit and its anti-windup included.</p>
</html>"));
end AdaptiveControllerSteps;
