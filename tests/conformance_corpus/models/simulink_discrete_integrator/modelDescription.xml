<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="DiscreteIntegrator" guid="{6a0f3d52-91be-4c7e-b2d8-5f4e1a9c03d7}" description="Discrete-time integrator, fixed-step discrete solver" version="1.12" author="" generationTool="Simulink (R2023b)" generationDateAndTime="2024-02-19T10:22:04Z" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="DiscreteIntegrator" needsExecutionTool="false" canHandleVariableCommunicationStepSize="false" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="cfmu.c"/>
      <File name="model.c"/>
    </SourceFiles>
  </CoSimulation>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="In1" valueReference="0" description="In1" causality="input" variability="discrete">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="Out1" valueReference="1" description="Out1" causality="output" variability="discrete" initial="calculated">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="K" valueReference="2" description="Gain of the integrator" causality="parameter" variability="tunable">
      <Real start="0.5"/>
    </ScalarVariable>
    <ScalarVariable name="x0" valueReference="3" description="Initial condition" causality="parameter" variability="fixed">
      <Real start="0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies="4"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
