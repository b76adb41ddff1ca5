within TwoMassDrive;
block AdaptiveStateController "IP speed controller with two additional feedbacks and load-torque compensation, its gains placed from an identified T2 at every instant"
  parameter Types.TimeConstant T1(min = 1e-6) = 0.203
    "Motor-side time constant used in the design";
  parameter Types.TimeConstant Tc(min = 1e-6) = 0.0026
    "Shaft time constant used in the design";
  parameter Types.TimeConstant T2N(min = 1e-6) = 0.203
    "Nominal load-side time constant, the unit of the bounds on the identified T2";
  parameter Real T2LowFactor(min = 1e-3) = 0.5
    "Lower bound of the T2 used in the design, as a multiple of T2N";
  parameter Real T2HighFactor(min = 1e-3) = 6.5
    "Upper bound of the T2 used in the design, as a multiple of T2N";
  parameter Types.AngularFrequency omega0(min = 1e-3) = 40
    "Target resonant frequency of the closed loop (both pole pairs)";
  parameter Types.DampingRatio xi(min = 1e-3) = 0.7
    "Target damping ratio of the closed loop (both pole pairs)";
  parameter Types.PerUnit meMax(min = 1e-6) = 3
    "Limit of the electromagnetic torque, symmetric";
  input Types.PerUnit wRef "Speed reference for the load speed";
  input Types.PerUnit w1 "Motor speed (measured)";
  input Types.PerUnit w2 "Load speed (estimated)";
  input Types.PerUnit ms "Shaft torque (estimated)";
  input Types.PerUnit mL "Load torque (estimated)";
  input Types.TimeConstant T2Hat(start = 0.203) "Identified load-side time constant";
  output Types.PerUnit me "Electromagnetic torque command, limited to +/- meMax";
  output Types.TimeConstant T2Design "The T2 the gains are placed for: T2Hat bounded to [T2LowFactor, T2HighFactor]*T2N";
  Types.IntegralGain KI "Integral gain";
  Types.Gain KP "Proportional gain (on the load speed)";
  Types.Gain k1 "Gain of the shaft-torque feedback";
  Types.Gain k2 "Gain of the motor/load speed-difference feedback";
  Types.Gain kL1 "Gain of the load-torque compensation";
  Types.PerUnit meDemand "Torque command before the limiter";
  Real xI(start = 0, fixed = true, unit = "s") "Integral of the load-speed error";
equation
  T2Design = min(max(T2Hat, T2LowFactor*T2N), T2HighFactor*T2N);
  KI = T1*T2Design*Tc*omega0^4;
  KP = 4*xi*T1*T2Design*Tc*omega0^3;
  k1 = ((4*xi^2 + 2)*T1*T2Design*Tc*omega0^2 - T1 - T2Design)/T2Design;
  k2 = 4*xi*T1*omega0;
  kL1 = 1 + k1;
  meDemand = KI*xI - KP*w2 - k1*ms - k2*(w1 - w2) + kL1*mL;
  me = min(max(meDemand, -meMax), meMax);
  der(xI) = wRef - w2 + (me - meDemand)/KP;
  annotation (Documentation(info = "<html>
<p>The speed controller of the adaptive drive (Figure 7 of Wr&oacute;bel et al., Energies 2026,
19, 28): an IP controller on the load speed (the integral part on the speed error, the
proportional part on the load speed alone, so that a reference step excites no zero), the two
additional feedbacks of <a href=\"modelica://TwoMassDrive.StateController\">StateController</a>
from the shaft torque and from the speed difference, and a compensation of the load torque:</p>
<pre>
  me* = KI&middot;&int;(wRef - w2)dt - KP&middot;w2 - k1&middot;ms - k2&middot;(w1 - w2) + kL1&middot;mL
  me  = min(max(me*, -meMax), meMax)
</pre>
<p>The shaft torque, the load torque and the load speed are not measured on a drive: they come
from an estimator, as does the identified load time constant <code>T2Hat</code>.</p>
<h4>Gains from the identified T2</h4>
<p>Moving the proportional part from the error to the feedback changes the zeros of the
closed loop, not its characteristic polynomial, so the pole placement of StateController holds
unchanged: with T2 = <code>T2Design</code>,</p>
<pre>
  KI = &omega;0^4&middot;T1&middot;T2&middot;Tc          KP = 4&xi;&omega;0^3&middot;T1&middot;T2&middot;Tc
  k1 = ((4&xi;^2 + 2)&middot;&omega;0^2&middot;T1&middot;T2&middot;Tc - T1 - T2)/T2    k2 = 4&xi;&omega;0&middot;T1
</pre>
<p>places both pole pairs of the unsaturated loop at frequency &omega;0 and damping &xi;. The
gains are equations, not parameters: they follow <code>T2Hat</code> at every instant.</p>
<h4>Bumpless retuning</h4>
<p>The state is the integral of the speed error x<sub>I</sub>, not the integral part's output.
In a steady state at constant speed (w1 = w2 = w, ms = mL = me) the command balances when
KI&middot;x<sub>I</sub> = KP&middot;w (the load term below cancels the load), so
x<sub>I</sub> = (KP/KI)&middot;w = (4&xi;/&omega;0)&middot;w, which does not depend on T2:
a new T2 moves the gains without moving the command. Had the integral part's output been kept
as the state, its steady state KP&middot;w would be T2's, and every change of the estimate at
speed would put a step of (&Delta;KP)&middot;w into the torque (tens of per unit for a change
of T2 by one T2N at 1 pu).</p>
<h4>Bounds on the identified T2</h4>
<p><code>T2Design</code> is <code>T2Hat</code> bounded to [0.5, 6.5]&middot;T2N, the interval
the MNEKF article assumes and over which these gains are positive (k1 from 0.34 to 2.2 with the
default target): an absurd estimate (a filter's transient, a diverged member) then retunes the
loop at most to a design of that interval, for which the loop is stable.</p>
<h4>Load-torque compensation</h4>
<p>In a steady state at constant speed the shaft carries the load (ms = mL) and the motor torque
equals it (me = mL). Without compensation the command
me = KI&middot;x<sub>I</sub> - KP&middot;w2 - k1&middot;mL must then come from the integral
part, which has to move by (1 + k1)&middot;mL after every load step, by an amount that depends
on T2 through k1. With</p>
<pre>
  kL1 = 1 + k1
</pre>
<p>the feed-forward term kL1&middot;mL supplies exactly that: the integral part's steady state is
the same with and without load (and for every T2), so a load step that the estimator sees is
compensated without waiting for the integrator. kL1 follows T2Design through k1. It leaves the
poles unchanged (for the design, mL is an input of the controller, not a state of the loop).</p>
<h4>Anti-windup</h4>
<p>Back-calculation with the tracking time constant KP/KI, as in StateController, on the
integral of the error: der(x<sub>I</sub>) = wRef - w2 + (me - me*)/KP.</p>
</html>"));
end AdaptiveStateController;
