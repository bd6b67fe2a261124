"""clothlayer: the clothing layer of dressed-human motion, learned and synthesized.

The package implements the method of "Analyzing Clothing Layer Deformation Statistics of
3D Human Motions" (offset layer over a statistical body, PCA, MLP regression) on the Anny
body model. It imports no web, database or queue code; ``client/``, a client of the service's
HTTP API (httpx, tuspy), is imported only by code that asks for it.

Where things live:

- ``formats/``: files in and out (OBJ, PLY, NPZ, PC2, glTF, dataset bundles): bytes become arrays.
- ``sequence``: the validated in-memory data (clothing and body sequences, datasets).
- ``body/``: the body-model protocol and its Anny implementation (skinning, unpose, repose).
- ``association``, ``offsets``, ``subspace``, ``features``, ``regression``: arrays become a model.
- ``model``: a trained model as a folder of arrays and a checksummed JSON manifest.
- ``synthesis``: a model becomes a new sequence.
- ``metrics``, ``synthetic``, ``garments``, ``motion``: evaluation and generated data.
- ``client/``: uploads, training, synthesis and downloads on a server, over HTTP.
"""

__version__ = "0.1.0"
