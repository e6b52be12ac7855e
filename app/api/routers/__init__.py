"""The API's endpoints, one router per area: :mod:`.data` (health, robots, scenes),
:mod:`.plan` (one plan, a batch) and :mod:`.jobs` (background batches)."""
