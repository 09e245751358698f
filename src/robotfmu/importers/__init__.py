"""Robot-format importers: each reads one format into a :class:`~robotfmu.importers.chain.Chain`
(links, joints, inertias, limits), and :func:`~robotfmu.importers.chain.write_description`
turns a chain and a motor table into a robot description table. See docs/where-to-add.md.
"""
