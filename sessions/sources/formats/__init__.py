"""Recording formats, one module a job (docs/formats.md).

The generic import format (``recording``: what a labelled recording holds; ``segments``: its labelled
stretches and their CSV; ``validation``: raw arrays checked into an ``ImportRecording``), its two
containers' readers (``npz_reader``, ``csv_reader``) and writers (``writers``), and the readers of
other files into the same form (``xdf_reader``; ``dumper`` reads yarpdatadumper folders,
``dumper_conversion`` turns one into an import recording; ``epi_touch``: the Epi data set).
``reader`` opens any import file by its suffix; ``quality`` is ``import --check``'s warnings;
``layout_naming`` registers a non-iCub array's taxel positions as a layout.
"""
