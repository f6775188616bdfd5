def main(argv=None):
    raise SystemExit("htlab: not implemented yet")
