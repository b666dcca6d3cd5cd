from omnihinf.cli import main

main()
