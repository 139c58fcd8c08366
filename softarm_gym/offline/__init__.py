"""Offline data: Minari datasets of the classical controller (:mod:`.datasets`) and behaviour cloning (:mod:`.bc`).

Needs the ``offline`` extra (``pip install "softarm-gym[offline]"``: minari; BC also needs ``train``).
"""
