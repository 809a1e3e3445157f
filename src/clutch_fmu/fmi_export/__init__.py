"""What both kinds of our FMUs share: variable declarations, modelDescription.xml, archives, the C
toolchain."""
