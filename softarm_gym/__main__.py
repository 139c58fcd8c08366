from softarm_gym.cli import main

main()
