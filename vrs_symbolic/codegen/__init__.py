"""C code generation for the module microcontrollers (``vrs codegen``)."""
