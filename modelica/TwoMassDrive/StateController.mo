within TwoMassDrive;
block StateController "PI speed controller on the load speed with shaft-torque and speed-difference feedbacks, pole placement"
  parameter Types.TimeConstant T1(min = 1e-6) = 0.203
    "Motor-side time constant used in the design";
  parameter Types.TimeConstant T2Design(min = 1e-6) = 0.203
    "Load-side time constant used in the design (nominal T2N unless identified)";
  parameter Types.TimeConstant Tc(min = 1e-6) = 0.0026
    "Shaft time constant used in the design";
  parameter Types.AngularFrequency omega0(min = 1e-3) = 40
    "Target resonant frequency of the closed loop (both pole pairs)";
  parameter Types.DampingRatio xi(min = 1e-3) = 0.7
    "Target damping ratio of the closed loop (both pole pairs)";
  parameter Types.PerUnit meMax(min = 1e-6) = 3
    "Limit of the electromagnetic torque, symmetric";
  parameter Types.IntegralGain KI = T1*T2Design*Tc*omega0^4
    "Integral gain of the speed controller";
  parameter Types.Gain KP = 4*xi*T1*T2Design*Tc*omega0^3
    "Proportional gain of the speed controller";
  parameter Types.Gain k1 = ((4*xi^2 + 2)*T1*T2Design*Tc*omega0^2 - T1 - T2Design)/T2Design
    "Gain of the shaft-torque feedback";
  parameter Types.Gain k2 = 4*xi*T1*omega0
    "Gain of the motor/load speed-difference feedback";
  parameter Types.TimeConstant Taw = KP/KI
    "Tracking time constant of the back-calculation anti-windup (the integral time)";
  input Types.PerUnit wRef "Speed reference for the load speed";
  input Types.PerUnit w1 "Motor speed (measured)";
  input Types.PerUnit w2 "Load speed (measured or estimated)";
  input Types.PerUnit ms "Shaft torque (measured or estimated)";
  output Types.PerUnit me "Electromagnetic torque command, limited to +/- meMax";
  Types.PerUnit meDemand "Torque command before the limiter";
  Types.PerUnit mI(start = 0, fixed = true) "Output of the integral part";
equation
  meDemand = KP*(wRef - w2) + mI - k1*ms - k2*(w1 - w2);
  me = min(max(meDemand, -meMax), meMax);
  der(mI) = KI*(wRef - w2) + (me - meDemand)/Taw;
  annotation (Documentation(info = "<html>
<p>Speed control of the two-mass system with a PI controller acting on the load-speed error and
two additional feedbacks, from the shaft torque (gain k1) and from the difference of motor and
load speeds (gain k2). The torque loop of the motor is taken as ideal (the command is the
electromagnetic torque):</p>
<pre>
  me* = KP&middot;(wRef - w2) + KI&middot;&int;(wRef - w2)dt - k1&middot;ms - k2&middot;(w1 - w2)
  me  = min(max(me*, -meMax), meMax)
</pre>
<h4>Pole placement</h4>
<p>With the integrator state x<sub>I</sub> = &int;(wRef - w2)dt and the plant of
<a href=\"modelica://TwoMassDrive.Plant\">Plant</a>, the unsaturated closed loop has the state
vector [w1, w2, ms, x<sub>I</sub>] and the characteristic polynomial</p>
<pre>
  s^4 + (k2/T1)&middot;s^3 + ((1 + k1)&middot;T2 + T1)/(T1&middot;T2&middot;Tc)&middot;s^2
      + KP/(T1&middot;T2&middot;Tc)&middot;s + KI/(T1&middot;T2&middot;Tc)
</pre>
<p>(derived symbolically with sympy as det(sI - A)). Equating it with the target
(s^2 + 2&xi;&omega;<sub>0</sub>s + &omega;<sub>0</sub><sup>2</sup>)<sup>2</sup>, two equal pole
pairs of frequency &omega;<sub>0</sub> and damping &xi;, gives, coefficient by coefficient and
with T2 = T2Design:</p>
<pre>
  k2 = 4&xi;&omega;0&middot;T1
  k1 = ((4&xi;^2 + 2)&middot;&omega;0^2&middot;T1&middot;T2&middot;Tc - T1 - T2)/T2
  KP = 4&xi;&omega;0^3&middot;T1&middot;T2&middot;Tc
  KI = &omega;0^4&middot;T1&middot;T2&middot;Tc
</pre>
<h4>Default target</h4>
<p>&xi; = 0.7 is the usual compromise between speed and overshoot. &omega;<sub>0</sub> = 40 rad/s
lies below the open-loop shaft resonance (61.6 rad/s at T2N) and above
&omega;<sub>r</sub>/sqrt(2 + 4&xi;<sup>2</sup>) = 31 rad/s, below which k1 would turn negative
(positive feedback of the shaft torque). With these values KP = 19.2, KI = 274 1/s,
k1 = 1.34, k2 = 22.7, and the loop designed at T2N stays stable for any true T2 in
[0.5, 6.5]&middot;T2N (its slowest pole moves from -18.9 to -2.1 1/s), the interval the MNEKF
article assumes. At 40 rad/s a reference step of 1 pu drives the torque into its limit, which
the anti-windup handles.</p>
<h4>Anti-windup</h4>
<p>Back-calculation: the integral part is corrected by (me - me*)/Taw. With Taw = KP/KI the
error term cancels while the limit is active, so the integral part tracks the value that keeps
the controller output at the limit and the loop leaves saturation without overshoot from a
wound-up integrator.</p>
</html>"));
end StateController;
