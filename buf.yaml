# buf configuration: the skyhold.v1 contract is linted with the STANDARD
# rules, and `make ci` checks it for breaking changes against main.
version: v2
modules:
  - path: proto
lint:
  use:
    - STANDARD
breaking:
  use:
    - FILE
