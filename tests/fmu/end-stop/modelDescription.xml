<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="EndStop" guid="{hil-test-end-stop-1}"
  description="A carriage on a spring and a damper against an end stop, with a brake that engages at a time"
  generationTool="hand-written (tests/fmu/end-stop)" variableNamingConvention="flat" numberOfEventIndicators="1">
  <ModelExchange modelIdentifier="end_stop" canNotUseMemoryManagementFunctions="true"/>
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
    <ScalarVariable name="mass_kg" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real start="2" unit="kg"/></ScalarVariable>
    <ScalarVariable name="damping_n_s_m" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="1.5" unit="N.s/m"/></ScalarVariable>
    <ScalarVariable name="stiffness_n_m" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real start="50" unit="N/m"/></ScalarVariable>
    <ScalarVariable name="stop_m" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real start="1e9" unit="m"/></ScalarVariable>
    <ScalarVariable name="restitution" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Real start="0.5" unit="1"/></ScalarVariable>
    <ScalarVariable name="brake_at_s" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="1e9" unit="s"/></ScalarVariable>
    <ScalarVariable name="brake_damping_n_s_m" valueReference="6" causality="parameter" variability="fixed" initial="exact"><Real start="20" unit="N.s/m"/></ScalarVariable>
    <ScalarVariable name="vir_v" valueReference="7" causality="input" variability="continuous"><Real start="0" unit="V"/></ScalarVariable>
    <ScalarVariable name="position_m" valueReference="8" causality="output" variability="continuous" initial="exact"><Real start="0" unit="m"/></ScalarVariable>
    <ScalarVariable name="velocity_m_s" valueReference="9" causality="output" variability="continuous" initial="exact"><Real start="0" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(position_m)" valueReference="10" causality="local" variability="continuous" initial="calculated"><Real derivative="9" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(velocity_m_s)" valueReference="11" causality="local" variability="continuous" initial="calculated"><Real derivative="10" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="drive_gain_n_v" valueReference="13" causality="parameter" variability="fixed" initial="exact"><Real start="1" unit="N/V"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="11" dependencies="10"/>
      <Unknown index="12" dependencies="8 9 10"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="11"/>
      <Unknown index="12"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
