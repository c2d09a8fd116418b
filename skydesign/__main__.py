from skydesign.cli import main

main()
