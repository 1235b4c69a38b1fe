"""Muscles: Millard2012 force law, musculotendon paths and wrapping."""
