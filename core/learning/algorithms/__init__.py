"""The learner algorithms, one module each, every one a core.learning.trainer.Trainer: paper.py (Algorithm 1,
the paper's), vdn.py, guided.py (potential-guided), qmix.py, guided_qmix.py (guided.py's guidance, then
qmix.py's TD). core.learning.learner maps their names."""
