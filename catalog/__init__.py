"""Shipped data, installed as ``knotplan.catalog``: named target states and cost tables."""
