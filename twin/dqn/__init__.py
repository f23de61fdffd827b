"""The DQN of Oliff et al. 2020 (paper §3): the algorithm alone.

``agent`` (online and target networks, the hand-written backward pass and Adam
update, epsilon-greedy action), ``network`` (the MLP), ``replay`` (experience
replay of raw observations), ``normalize`` (progressive min-max), ``checkpoint``
(atomic, checksummed files) and ``policy`` (a trained network as a
controller). The environments it learns on are in :mod:`twin.env`; the runs
that train and evaluate it are in :mod:`twin.experiments`.
"""
