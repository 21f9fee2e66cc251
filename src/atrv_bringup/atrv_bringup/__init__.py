"""Bring-up of the ATRV door opener: the params files, installed to share/."""
