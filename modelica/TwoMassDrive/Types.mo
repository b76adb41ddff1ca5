within TwoMassDrive;
package Types "Quantity types of the per-unit drive models"
  type PerUnit = Real (final quantity = "PerUnit", final unit = "1")
    "Per-unit quantity (speed or torque relative to its nominal value)";
  type TimeConstant = Real (final quantity = "Time", final unit = "s")
    "Mechanical time constant";
  type AngularFrequency = Real (final quantity = "AngularFrequency", final unit = "rad/s")
    "Angular frequency";
  type DampingRatio = Real (final quantity = "DampingRatio", final unit = "1")
    "Damping ratio of a second-order pole pair";
  type Gain = Real (final unit = "1") "Dimensionless controller gain";
  type IntegralGain = Real (final unit = "1/s") "Integral gain of a per-unit controller";

  annotation (Documentation(info = "<html>
<p>Types with units for the per-unit models. Speeds and torques are dimensionless (unit
<code>\"1\"</code>); time constants are in seconds.</p>
</html>"));
end Types;
