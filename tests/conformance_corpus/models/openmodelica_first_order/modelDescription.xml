<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="FirstOrderLag"
  guid="{8f1c2b3a-6d2e-4f0b-9a41-3c5e7d9b1a20}"
  description="y = k u / (T s + 1)"
  generationTool="OpenModelica Compiler OMCompiler v1.22.1"
  generationDateAndTime="2024-03-12T09:14:27Z"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="FirstOrderLag"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously = "false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="cfmu.c"/>
      <File name="model.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="logEvents" />
    <Category name="logSingularLinearSystems" description="logSingularLinearSystems" />
    <Category name="logNonlinearSystems" description="logNonlinearSystems" />
    <Category name="logDynamicStateSelection" description="logDynamicStateSelection" />
    <Category name="logStatusWarning" description="logStatusWarning" />
    <Category name="logStatusDiscard" description="logStatusDiscard" />
    <Category name="logStatusError" description="logStatusError" />
    <Category name="logStatusFatal" description="logStatusFatal" />
    <Category name="logStatusPending" description="logStatusPending" />
    <Category name="logAll" description="logAll" />
    <Category name="logFmi2Call" description="logFmi2Call" />
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" tolerance="1e-06" stepSize="0.002"/>
  <ModelVariables>
  <!-- Index of variable = "1" -->
  <ScalarVariable
    name="lag.y"
    valueReference="0"
    description="Connector of Real output signal"
    initial="exact">
    <Real start="0.0"/>
  </ScalarVariable>
  <!-- Index of variable = "2" -->
  <ScalarVariable
    name="der(lag.y)"
    valueReference="1"
    description="der(Connector of Real output signal)"
    initial="calculated">
    <Real derivative="1"/>
  </ScalarVariable>
  <!-- Index of variable = "3" -->
  <ScalarVariable
    name="u"
    valueReference="2"
    causality="input">
    <Real start="1.0"/>
  </ScalarVariable>
  <!-- Index of variable = "4" -->
  <ScalarVariable
    name="lag.u"
    valueReference="2"
    description="Connector of Real input signal"
    initial="calculated">
    <Real/>
  </ScalarVariable>
  <!-- Index of variable = "5" -->
  <ScalarVariable
    name="y"
    valueReference="0"
    causality="output"
    initial="calculated">
    <Real/>
  </ScalarVariable>
  <!-- Index of variable = "6" -->
  <ScalarVariable
    name="k"
    valueReference="3"
    variability="tunable"
    causality="parameter"
    initial="exact">
    <Real start="2.0"/>
  </ScalarVariable>
  <!-- Index of variable = "7" -->
  <ScalarVariable
    name="lag.k"
    valueReference="3"
    description="Gain"
    variability="tunable"
    causality="calculatedParameter"
    initial="calculated">
    <Real/>
  </ScalarVariable>
  <!-- Index of variable = "8" -->
  <ScalarVariable
    name="lag.gain"
    valueReference="3"
    description="k as the block sees it"
    initial="calculated">
    <Real/>
  </ScalarVariable>
  <!-- Index of variable = "9" -->
  <ScalarVariable
    name="lag.T"
    valueReference="4"
    description="Time Constant"
    variability="fixed"
    causality="parameter"
    initial="exact">
    <Real start="0.5" unit="s"/>
  </ScalarVariable>
  <!-- Index of variable = "10" -->
  <ScalarVariable
    name="lag.initType"
    valueReference="5"
    description="Type of initialization (1: no init, 2: steady state, 3/4: initial output)"
    variability="constant"
    initial="exact">
    <Integer start="4"/>
  </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5" dependencies="1" dependenciesKind="dependent" />
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="1 3" dependenciesKind="dependent dependent" />
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2" dependencies="1 3 6 9" dependenciesKind="dependent dependent dependent dependent" />
      <Unknown index="5" dependencies="1" dependenciesKind="dependent" />
      <Unknown index="7" dependencies="6" dependenciesKind="dependent" />
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
