"""Generated protobuf and gRPC stubs of the `skyhold.v1` contract.

Do not edit the `*_pb2*` files: `clients/python/scripts/generate.py` writes them
from `proto/skyhold/v1/`.
"""
