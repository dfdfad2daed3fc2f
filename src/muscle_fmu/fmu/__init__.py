"""The FMU: ModelStructure, modelDescription.xml, generated C tables, the build, the in-process library and validation."""
