"""C generation: the view-models, the printer, the templates, the compiled build, the report.

Only these light constants live here, so that the command line can show them without loading
the code generator.
"""

#: the C types the generated code's reals can be (``<NAME>_REAL``)
SCALARS = ("double", "float")
#: the generated code's reals, by default
SCALAR = "double"
