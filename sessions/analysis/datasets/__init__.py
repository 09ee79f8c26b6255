"""Importers of published labelled touch data sets into the generic labelled-recording form."""
