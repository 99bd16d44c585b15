"""Geometry shared by images and simulations: polygons, the periodic box, the polygon network."""
