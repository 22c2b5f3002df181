"""Chapter 5: ensembles of liquids teach Baxter to draw the square, triangle and circle.

``python -m chapters.ch5 --help`` lists the options; ``make chapter5`` runs the thesis's counts and
``make demo`` a reduced square.
"""
