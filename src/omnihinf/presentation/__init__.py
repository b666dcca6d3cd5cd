"""Pages and animations of results on disk: the HTML report, GIF/MP4, identification figures.

It reads what :mod:`omnihinf.experiments`, :func:`omnihinf.simulate` and
``omnihinf identify`` wrote; the library and the experiments never import it.
"""
