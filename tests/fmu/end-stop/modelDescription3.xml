<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="EndStop" instantiationToken="{hil-test-end-stop-3}"
  description="A carriage on a spring and a damper against an end stop, with a brake that engages at a time"
  generationTool="hand-written (tests/fmu/end-stop)" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="end_stop" canGetAndSetFMUState="false"/>
  <UnitDefinitions>
    <Unit name="kg"/>
    <Unit name="N.s/m"/>
    <Unit name="N/m"/>
    <Unit name="m"/>
    <Unit name="1"/>
    <Unit name="s"/>
    <Unit name="N"/>
    <Unit name="m/s"/>
    <Unit name="m/s2"/>
    <Unit name="V"/>
    <Unit name="N/V"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" tolerance="1e-8"/>
  <ModelVariables>
    <Float64 name="time" valueReference="100" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="mass_kg" valueReference="0" causality="parameter" variability="fixed" start="2" unit="kg"/>
    <Float64 name="damping_n_s_m" valueReference="1" causality="parameter" variability="fixed" start="1.5" unit="N.s/m"/>
    <Float64 name="stiffness_n_m" valueReference="2" causality="parameter" variability="fixed" start="50" unit="N/m"/>
    <Float64 name="stop_m" valueReference="3" causality="parameter" variability="fixed" start="1e9" unit="m"/>
    <Float64 name="restitution" valueReference="4" causality="parameter" variability="fixed" start="0.5" unit="1"/>
    <Float64 name="brake_at_s" valueReference="5" causality="parameter" variability="fixed" start="1e9" unit="s"/>
    <Float64 name="brake_damping_n_s_m" valueReference="6" causality="parameter" variability="fixed" start="20" unit="N.s/m"/>
    <Float64 name="vir_v" valueReference="7" causality="input" variability="continuous" start="0" unit="V"/>
    <Float64 name="position_m" valueReference="8" causality="output" variability="continuous" initial="exact" start="0" unit="m"/>
    <Float64 name="velocity_m_s" valueReference="9" causality="output" variability="continuous" initial="exact" start="0" unit="m/s"/>
    <Float64 name="der(position_m)" valueReference="10" causality="local" variability="continuous" initial="calculated" derivative="8" unit="m/s"/>
    <Float64 name="der(velocity_m_s)" valueReference="11" causality="local" variability="continuous" initial="calculated" derivative="9" unit="m/s2"/>
    <Float64 name="stop_distance_m" valueReference="12" causality="local" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="drive_gain_n_v" valueReference="13" causality="parameter" variability="fixed" start="1" unit="N/V"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="8" dependencies=""/>
    <Output valueReference="9" dependencies=""/>
    <ContinuousStateDerivative valueReference="10"/>
    <ContinuousStateDerivative valueReference="11"/>
    <InitialUnknown valueReference="10"/>
    <InitialUnknown valueReference="11"/>
    <EventIndicator valueReference="12"/>
  </ModelStructure>
</fmiModelDescription>
