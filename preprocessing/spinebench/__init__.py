"""SpineBench in vitro tests (farghea/SpineBench, CC BY-NC 4.0): reader of the test files."""
